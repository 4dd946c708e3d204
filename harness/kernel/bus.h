/* The lockstep CAN medium of harness/bus/network.py for a bus without faults, in plain C: frames queued per node,
 * arbitration by id (then age), each frame on the wire for its exact length (wire.c), delivered to every other
 * node at its end, bus statistics, and each delivered frame written to a BLF log (blf.c). A frame may wait before
 * arbitration (a sender fault's delay: the faults themselves act in Python, bus_type.c hands them the frames they
 * target); fault confinement and the wire faults stay in Python; network.py is the reference this is held to. */
#ifndef HARNESS_KERNEL_BUS_H
#define HARNESS_KERNEL_BUS_H

#include <stddef.h>
#include <stdint.h>

#include "blf.h"

enum { FRAME_EXTENDED = 1, FRAME_REMOTE = 2, FRAME_FD = 4, FRAME_BRS = 8, FRAME_ESI = 16, FRAME_ERROR = 32 };

#define BUS_TX_QUEUE_LIMIT 256 /* network.py's TX_QUEUE_LIMIT */

typedef struct {
    uint32_t id;
    unsigned flags;
    uint8_t dlc;     /* as can.Message keeps it */
    uint8_t length;  /* data bytes */
    uint8_t data[64];
} BusFrame;

typedef struct {
    BusFrame frame;
    int64_t end_ns;
} Delivery;

typedef struct {
    Delivery *items;
    size_t head, count, capacity;
    int receive_own, attached, queued;
} Inbox;

typedef struct {
    BusFrame frame;
    int64_t ready_ns, enqueued_ns;
    uint64_t sequence;
    size_t node;
} Pending;

typedef struct {
    uint32_t id;
    int64_t latency_ns;
} Latency;

typedef struct {
    double bit_ns, data_bit_ns;
    int64_t now_ns, bus_free_ns, window_ns;
    int channel;                  /* the channel number delivered frames carry (BLF stores it plus one) */
    Inbox *nodes;
    size_t n_nodes, nodes_capacity;
    Pending *pending;
    size_t n_pending, pending_capacity;
    int in_flight;
    size_t flight;                /* index into pending */
    int64_t flight_start, flight_end;
    uint64_t sequence;
    int64_t *busy;                /* ns on the wire per load window */
    size_t n_busy;
    Latency *latencies;
    size_t n_latencies, latencies_capacity;
    long frames;
    int64_t last_end_ns;
    BlfWriter *recorder;          /* NULL: no log */
} Bus;

typedef enum { BUS_OK, BUS_ENOMEM, BUS_EFRAME, BUS_ELOG } BusStatus;

void bus_init(Bus *bus, double bitrate, double data_bitrate, int64_t window_ns, int channel);
void bus_free(Bus *bus);

/* A node on the wire; its index, or -1 without memory. */
long bus_add_node(Bus *bus, int receive_own);

/* The node leaves: nothing more is delivered to it and its queued frames are dropped (one on the wire ends). */
void bus_detach(Bus *bus, size_t node);

/* Queue a frame from `node` at the bus's current time: 1 queued, 0 refused (its controller is full), -1 no memory. */
int bus_submit(Bus *bus, size_t node, const BusFrame *frame);

/* The same, the frame ready for arbitration only from `ready_ns` (a sender fault's delay). */
int bus_submit_at(Bus *bus, size_t node, const BusFrame *frame, int64_t ready_ns);

/* Run the bus to `until_ns`: every frame whose transmission ends by then is delivered (and logged). */
BusStatus bus_advance(Bus *bus, int64_t until_ns);

/* The next delivery of a node's inbox, or NULL. */
const Delivery *bus_next(Bus *bus, size_t node);

/* (ns + offset) / divisor rounded to the nearest double (ties to even), as Python's int / int gives it. */
double exact_ratio(int64_t numerator, int64_t divisor);

#endif
