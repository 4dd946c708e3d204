/* A BLF (Vector Binary Logging Format) writer that writes, for the same frames, the file python-can 4.6.1's
   can.io.BLFWriter writes, byte for byte: the same header (statistics, SYSTEMTIME start and stop), the same
   uncompressed objects (CAN_MESSAGE, CAN_FD_MESSAGE, CAN_ERROR_EXT with a v1 header in 1 ns units) cut into
   LOG_CONTAINERs of exactly max_container bytes, deflated by zlib at the same level, the same padding.
   Plain C, no Python: the binding is blfmodule.c. */
#ifndef HARNESS_KERNEL_BLF_H
#define HARNESS_KERNEL_BLF_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#define BLF_MAX_CONTAINER_SIZE (128 * 1024) /* python-can's max_container_size */
#define BLF_DEFAULT_COMPRESSION (-1)        /* zlib's Z_DEFAULT_COMPRESSION */

/* The frame kinds and bits of BlfFrame.flags (what can.Message says with its booleans). */
enum {
    BLF_EXTENDED = 1 << 0, /* is_extended_id */
    BLF_REMOTE = 1 << 1,   /* is_remote_frame */
    BLF_TX = 1 << 2,       /* not is_rx */
    BLF_FD = 1 << 3,       /* is_fd */
    BLF_BRS = 1 << 4,      /* bitrate_switch (FD only) */
    BLF_ESI = 1 << 5,      /* error_state_indicator (FD only) */
    BLF_ERROR = 1 << 6,    /* is_error_frame (wins over FD) */
};

typedef enum {
    BLF_OK = 0,
    BLF_EIO,      /* a read or write of the file failed: errno says why */
    BLF_ENOMEM,   /* no memory for the buffer */
    BLF_EZLIB,    /* zlib refused (level out of range, or its own failure) */
    BLF_EFIELD,   /* a value does not fit its field (python-can: struct.error) */
    BLF_ENAN,     /* a timestamp arithmetic gave NaN (python-can: ValueError from int()) */
    BLF_EINF,     /* a timestamp arithmetic gave infinity (python-can: OverflowError from int()) */
    BLF_ETIME_T,  /* a header time does not fit time_t (python-can: OverflowError) */
    BLF_EOVERFLOW, /* a header time's year does not fit struct tm (python-can: OSError EOVERFLOW) */
    BLF_EYEAR,    /* a header time's year is beyond 9999 (python-can: ValueError) */
    BLF_ECLOSED,  /* the writer is closed */
} BlfStatus;

/* One frame as can.Message gives it: `arbitration_id` and `dlc` as the message holds them (dlc is the byte count
   for FD, as python-can keeps it), `channel` the BLF channel number (python-can: message channel + 1, or the
   writer's default). Wide types so that out-of-range values are refused here, as python-can's struct refuses. */
typedef struct {
    double timestamp; /* seconds, as the message carries them */
    int64_t arbitration_id;
    int64_t dlc;
    int64_t channel;
    unsigned flags; /* BLF_EXTENDED | BLF_REMOTE | ... */
    const uint8_t *data;
    size_t length;
} BlfFrame;

typedef struct {
    FILE *file;
    uint8_t *buffer;          /* uncompressed objects not yet in a container */
    size_t buffered;          /* bytes in buffer */
    size_t capacity;          /* bytes allocated */
    size_t max_container;     /* uncompressed bytes per container */
    uint8_t *deflated;        /* scratch for one compressed container */
    size_t deflated_capacity;
    int compression_level;    /* -1..9; 0 stores containers uncompressed */
    uint64_t uncompressed_size; /* header statistic */
    uint64_t object_count;    /* header statistic */
    int has_start, has_stop;
    double start, stop;       /* seconds: start truncated to the ms, stop the last frame's */
} BlfWriter;

/* Opens `path` for writing ("wb") and writes the placeholder header. BLF_EIO with errno on failure (nothing to
   close then). max_container 0 means BLF_MAX_CONTAINER_SIZE. */
BlfStatus blf_open(BlfWriter *writer, const char *path, int compression_level, size_t max_container);

/* Adds one frame; flushes a container when the buffer reaches max_container. A frame refused (BLF_EFIELD) changes
   nothing; a timestamp refused changes what python-can's _add_object changes before it raises. */
BlfStatus blf_write(BlfWriter *writer, const BlfFrame *frame);

/* Writes the buffer's first max_container bytes as one container (no-op when empty). */
BlfStatus blf_flush(BlfWriter *writer);

/* Flushes, rewrites the header with the statistics and closes the file (always closed afterwards, whatever the
   status; a header time python-can cannot convert leaves the placeholder header, as python-can does). */
BlfStatus blf_close(BlfWriter *writer);

/* Frees the buffers and closes the file without flushing or rewriting the header. */
void blf_discard(BlfWriter *writer);

#endif
