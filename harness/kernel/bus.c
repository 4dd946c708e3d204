/* The fault-free lockstep bus: arbitration, exact frame timing, delivery at the end of frame, statistics, log. */
#include "bus.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "wire.h"

#define INTERMISSION_BITS 3
#define EPOCH_UNIX_NS INT64_C(946684800000000000) /* buscontract.sync: virtual time counts from 2000-01-01 */

void bus_init(Bus *bus, double bitrate, double data_bitrate, int64_t window_ns, int channel) {
    memset(bus, 0, sizeof *bus);
    bus->bit_ns = 1e9 / bitrate;
    bus->data_bit_ns = 1e9 / data_bitrate;
    bus->window_ns = window_ns;
    bus->channel = channel;
    wire_init();
}

void bus_free(Bus *bus) {
    for (size_t i = 0; i < bus->n_nodes; i++) free(bus->nodes[i].items);
    free(bus->nodes);
    free(bus->pending);
    free(bus->busy);
    free(bus->latencies);
    memset(bus, 0, sizeof *bus);
}

static int grow(void **items, size_t *capacity, size_t needed, size_t size) {
    if (needed <= *capacity) return 1;
    size_t grown = *capacity ? *capacity * 2 : 16;
    while (grown < needed) grown *= 2;
    void *moved = realloc(*items, grown * size);
    if (!moved) return 0;
    *items = moved;
    *capacity = grown;
    return 1;
}

long bus_add_node(Bus *bus, int receive_own) {
    if (!grow((void **)&bus->nodes, &bus->nodes_capacity, bus->n_nodes + 1, sizeof(Inbox))) return -1;
    bus->nodes[bus->n_nodes] = (Inbox){NULL, 0, 0, 0, receive_own, 1, 0};
    return (long)bus->n_nodes++;
}

static void remove_pending(Bus *bus, size_t index) {
    bus->nodes[bus->pending[index].node].queued -= 1;
    memmove(&bus->pending[index], &bus->pending[index + 1], (bus->n_pending - index - 1) * sizeof(Pending));
    bus->n_pending -= 1;
    if (bus->in_flight && bus->flight > index) bus->flight -= 1;
}

void bus_detach(Bus *bus, size_t node) {
    bus->nodes[node].attached = 0;
    bus->nodes[node].count = 0;
    for (size_t i = bus->n_pending; i-- > 0;) {
        if (bus->pending[i].node != node || (bus->in_flight && bus->flight == i)) continue; /* on the wire: it ends */
        remove_pending(bus, i);
    }
}

int bus_submit_at(Bus *bus, size_t node, const BusFrame *frame, int64_t ready_ns) {
    Inbox *inbox = &bus->nodes[node];
    if (inbox->queued >= BUS_TX_QUEUE_LIMIT) return 0;
    if (!grow((void **)&bus->pending, &bus->pending_capacity, bus->n_pending + 1, sizeof(Pending))) return -1;
    bus->sequence += 1;
    bus->pending[bus->n_pending++] = (Pending){*frame, ready_ns, bus->now_ns, bus->sequence, node};
    inbox->queued += 1;
    return 1;
}

int bus_submit(Bus *bus, size_t node, const BusFrame *frame) { return bus_submit_at(bus, node, frame, bus->now_ns); }

/* Python's round() of a float to an int: half to even. */
static int64_t round_ns(double ns) { return (int64_t)nearbyint(ns); }

/* ns from start of frame to the end of its end-of-frame (FrameTiming.frame). */
static int frame_duration(const Bus *bus, const BusFrame *frame, int64_t *duration) {
    long nominal = 0, data_phase = 0;
    WireError error;
    if (frame->flags & FRAME_FD) {
        error = wire_fd_frame_bits(frame->id, frame->data, frame->length, frame->flags & FRAME_EXTENDED,
                                   (frame->flags & FRAME_BRS) != 0, &nominal, &data_phase);
        if (!(frame->flags & FRAME_BRS)) nominal += data_phase, data_phase = 0;
    } else {
        size_t length = (frame->flags & FRAME_REMOTE) ? 0 : frame->length;
        error = wire_classic_frame_bits(frame->id, frame->data, length, frame->flags & FRAME_EXTENDED, &nominal);
    }
    if (error) return 0;
    *duration = round_ns((double)(nominal - INTERMISSION_BITS) * bus->bit_ns + (double)data_phase * bus->data_bit_ns);
    return 1;
}

/* When the bus can next start a frame, or -1 if nothing is queued. */
static int64_t next_start(const Bus *bus) {
    int64_t earliest = -1;
    for (size_t i = 0; i < bus->n_pending; i++) {
        if (earliest < 0 || bus->pending[i].ready_ns < earliest) earliest = bus->pending[i].ready_ns;
    }
    if (earliest < 0) return -1;
    return earliest > bus->bus_free_ns ? earliest : bus->bus_free_ns;
}

/* The lowest id, then the oldest frame, among those ready at `start`. */
static size_t arbitrate(const Bus *bus, int64_t start) {
    size_t best = bus->n_pending;
    for (size_t i = 0; i < bus->n_pending; i++) {
        const Pending *p = &bus->pending[i];
        if (p->ready_ns > start) continue;
        if (best == bus->n_pending || p->frame.id < bus->pending[best].frame.id
            || (p->frame.id == bus->pending[best].frame.id && p->sequence < bus->pending[best].sequence))
            best = i;
    }
    return best;
}

static int add_busy(Bus *bus, int64_t start, int64_t end) {
    if (end > bus->last_end_ns) bus->last_end_ns = end;
    while (start < end) {
        size_t window = (size_t)(start / bus->window_ns);
        int64_t boundary = ((int64_t)window + 1) * bus->window_ns;
        int64_t chunk_end = end < boundary ? end : boundary;
        if (window >= bus->n_busy) {
            size_t capacity = bus->n_busy;
            if (!grow((void **)&bus->busy, &capacity, window + 1, sizeof(int64_t))) return 0;
            memset(bus->busy + bus->n_busy, 0, (capacity - bus->n_busy) * sizeof(int64_t));
            bus->n_busy = capacity;
        }
        bus->busy[window] += chunk_end - start;
        start = chunk_end;
    }
    return 1;
}

static int deliver(Bus *bus, size_t sender, const BusFrame *frame, int64_t end) {
    for (size_t i = 0; i < bus->n_nodes; i++) {
        Inbox *inbox = &bus->nodes[i];
        if (!inbox->attached || (i == sender && !inbox->receive_own)) continue;
        if (inbox->head + inbox->count == inbox->capacity && inbox->head > 0) { /* slide to the front */
            memmove(inbox->items, inbox->items + inbox->head, inbox->count * sizeof(Delivery));
            inbox->head = 0;
        }
        if (!grow((void **)&inbox->items, &inbox->capacity, inbox->head + inbox->count + 1, sizeof(Delivery)))
            return 0;
        inbox->items[inbox->head + inbox->count++] = (Delivery){*frame, end};
    }
    return 1;
}

static BusStatus log_frame(Bus *bus, const BusFrame *frame, int64_t end) {
    if (!bus->recorder) return BUS_OK;
    unsigned flags = 0;
    if (frame->flags & FRAME_EXTENDED) flags |= BLF_EXTENDED;
    if (frame->flags & FRAME_REMOTE) flags |= BLF_REMOTE;
    if (frame->flags & FRAME_FD) flags |= BLF_FD;
    if (frame->flags & FRAME_BRS) flags |= BLF_BRS;
    if (frame->flags & FRAME_ESI) flags |= BLF_ESI;
    BlfFrame logged = {exact_ratio(end + EPOCH_UNIX_NS, 1000000000), frame->id, frame->dlc, bus->channel + 1, flags,
                       frame->data, frame->length};
    return blf_write(bus->recorder, &logged) == BLF_OK ? BUS_OK : BUS_ELOG;
}

static BusStatus complete(Bus *bus) {
    Pending done = bus->pending[bus->flight];
    int64_t end = bus->flight_end;
    bus->in_flight = 0;
    remove_pending(bus, bus->flight);
    if (!deliver(bus, done.node, &done.frame, end)) return BUS_ENOMEM;
    bus->frames += 1;
    if (!add_busy(bus, bus->flight_start, end)) return BUS_ENOMEM;
    if (!grow((void **)&bus->latencies, &bus->latencies_capacity, bus->n_latencies + 1, sizeof(Latency)))
        return BUS_ENOMEM;
    bus->latencies[bus->n_latencies++] = (Latency){done.frame.id, end - done.enqueued_ns};
    BusStatus status = log_frame(bus, &done.frame, end);
    bus->bus_free_ns = end + round_ns(INTERMISSION_BITS * bus->bit_ns);
    return status;
}

BusStatus bus_advance(Bus *bus, int64_t until_ns) {
    for (;;) {
        if (bus->in_flight) {
            if (bus->flight_end > until_ns) break;
            BusStatus status = complete(bus);
            if (status != BUS_OK) return status;
            continue;
        }
        int64_t start = next_start(bus);
        if (start < 0 || start >= until_ns) break;
        if (start > bus->bus_free_ns) bus->bus_free_ns = start;
        size_t winner = arbitrate(bus, start);
        int64_t duration;
        if (!frame_duration(bus, &bus->pending[winner].frame, &duration)) return BUS_EFRAME;
        bus->in_flight = 1;
        bus->flight = winner;
        bus->flight_start = start;
        bus->flight_end = start + duration;
    }
    if (until_ns > bus->now_ns) bus->now_ns = until_ns;
    if (!bus->in_flight && until_ns > bus->bus_free_ns) bus->bus_free_ns = until_ns;
    return BUS_OK;
}

const Delivery *bus_next(Bus *bus, size_t node) {
    Inbox *inbox = &bus->nodes[node];
    if (!inbox->count) return NULL;
    const Delivery *next = &inbox->items[inbox->head];
    inbox->head += 1;
    inbox->count -= 1;
    if (!inbox->count) inbox->head = 0;
    return next;
}

double exact_ratio(int64_t numerator, int64_t divisor) {
    /* For 0 <= numerator < 2^63 and 0 < divisor, numerator / divisor < 2^53 (virtual time in seconds): take
     * q = floor(n 2^k / d) with 2^53 <= q < 2^54, whose last bit is the rounding bit, and round once, half to
     * even, to 53 bits: the one rounding Python's int / int makes. */
    if (numerator <= 0 || divisor <= 0) return (double)numerator / (double)divisor;
    unsigned __int128 n = (unsigned __int128)numerator, d = (unsigned __int128)divisor;
    const unsigned __int128 low = (unsigned __int128)1 << 53;
    if (n / d >= low) return (double)numerator / (double)divisor; /* outside the domain above: not used */
    int k = 0;
    while (((n << k) / d) < low) k++;
    unsigned __int128 q = (n << k) / d, r = (n << k) % d;
    uint64_t kept = (uint64_t)(q >> 1);
    int half = (int)(q & 1);
    if (half && (r != 0 || (kept & 1))) kept += 1;
    return ldexp((double)kept, 1 - k);
}
