/* The BLF writer of blf.h: python-can 4.6.1's BLFWriter (can/io/blf.py) in C, byte for byte. */
#define _POSIX_C_SOURCE 200809L /* fseeko, ftello */

#include "blf.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <zlib.h>

enum {
    FILE_HEADER_SIZE = 144,    /* the header padded to this */
    FILE_HEADER_PACKED = 72,   /* "<4sLBBBBBBBBQQLL8H8H" */
    OBJ_HEADER_BASE = 16,      /* "<4sHHLL": signature, header size, header version, object size, type */
    OBJ_HEADER_V1 = 16,        /* "<LHHQ": flags, client index, object version, timestamp */
    CONTAINER_HEADER = 16,     /* "<H6xL4x": compression method, uncompressed size */
    CAN_MSG_SIZE = 16,         /* "<HBBL8s" */
    CAN_FD_MSG_SIZE = 84,      /* "<HBBLLBBB5x64s" */
    CAN_ERROR_EXT_SIZE = 32,   /* "<HHLBBBxLLH2x8s" */
    MAX_OBJECT_DATA = CAN_FD_MSG_SIZE,
    MAX_OBJECT = OBJ_HEADER_BASE + OBJ_HEADER_V1 + MAX_OBJECT_DATA + 3,
};

enum { CAN_MESSAGE = 1, LOG_CONTAINER = 10, CAN_ERROR_EXT = 73, CAN_FD_MESSAGE = 100 };
enum { NO_COMPRESSION = 0, ZLIB_DEFLATE = 2, TIME_ONE_NANS = 2, APPLICATION_ID = 5 };

#define CAN_MSG_EXT 0x80000000u
#define REMOTE_FLAG 0x80u
#define DIR_FLAG 0x1u
#define FD_EDL 0x1u
#define FD_BRS 0x2u
#define FD_ESI 0x4u
#define UNIX_1990 631152000.0 /* earlier timestamps are "probably not a Unix timestamp": SYSTEMTIME zeros */

/* --- little-endian packing ---------------------------------------------------------------------------------- */
static void put16(uint8_t *out, uint32_t value) {
    out[0] = (uint8_t)value;
    out[1] = (uint8_t)(value >> 8);
}

static void put32(uint8_t *out, uint32_t value) {
    put16(out, value & 0xFFFFu);
    put16(out + 2, value >> 16);
}

static void put64(uint8_t *out, uint64_t value) {
    put32(out, (uint32_t)value);
    put32(out + 4, (uint32_t)(value >> 32));
}

static BlfStatus write_bytes(FILE *file, const void *bytes, size_t size) {
    if (size == 0) return BLF_OK;
    return fwrite(bytes, 1, size, file) == size ? BLF_OK : BLF_EIO;
}

/* --- SYSTEMTIME, as timestamp_to_systemtime (datetime.fromtimestamp(round(t, 3), utc)) ---------------------- */

/* round(x, 3): the nearest double to x correctly rounded to 3 decimals, ties to even (glibc's printf rounds the
   exact binary value as Python's dtoa does; strtod is correctly rounded as Python's is). */
static double round_to_ms(double x) {
    char text[512];
    snprintf(text, sizeof text, "%.3f", x);
    return strtod(text, NULL);
}

/* CPython's _PyTime_RoundHalfEven. */
static double round_half_even(double x) {
    double rounded = round(x);
    if (fabs(x - rounded) == 0.5) rounded = 2.0 * round(x / 2.0);
    return rounded;
}

/* Days since 1970-01-01 to the proleptic Gregorian date (H. Hinnant's civil_from_days). */
static void civil_from_days(int64_t days, int64_t *year, int *month, int *day) {
    int64_t z = days + 719468;
    int64_t era = (z >= 0 ? z : z - 146096) / 146097;
    int64_t doe = z - era * 146097;
    int64_t yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
    int64_t doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    int64_t mp = (5 * doy + 2) / 153;
    *day = (int)(doy - (153 * mp + 2) / 5 + 1);
    *month = (int)(mp < 10 ? mp + 3 : mp - 9);
    *year = yoe + era * 400 + (*month <= 2);
}

/* Whole seconds and microseconds of a timestamp, as CPython's _PyTime_ObjectToTimeval (ROUND_HALF_EVEN). */
static BlfStatus split_timestamp(double timestamp, int64_t *seconds, long *microseconds) {
    if (isnan(timestamp)) return BLF_ENAN;
    double whole;
    double fraction = round_half_even(modf(timestamp, &whole) * 1e6);
    if (fraction >= 1e6) {
        fraction -= 1e6;
        whole += 1.0;
    }
    if (!(whole < 9223372036854775808.0)) return BLF_ETIME_T; /* also +inf; negatives never come here */
    *seconds = (int64_t)whole;
    *microseconds = (long)fraction;
    return BLF_OK;
}

static BlfStatus systemtime(int has, double timestamp, uint16_t out[8]) {
    memset(out, 0, 8 * sizeof out[0]);
    if (!has || timestamp < UNIX_1990) return BLF_OK;
    int64_t seconds;
    long microseconds;
    BlfStatus status = split_timestamp(round_to_ms(timestamp), &seconds, &microseconds);
    if (status != BLF_OK) return status;
    int64_t days = seconds / 86400, in_day = seconds % 86400, year;
    int month, day;
    civil_from_days(days, &year, &month, &day);
    if (year - 1900 > INT_MAX) return BLF_EOVERFLOW; /* gmtime's EOVERFLOW */
    if (year > 9999) return BLF_EYEAR;
    uint16_t fields[8] = {(uint16_t)year, (uint16_t)month, (uint16_t)((days + 4) % 7), /* 1970-01-01: Thursday */
                          (uint16_t)day, (uint16_t)(in_day / 3600), (uint16_t)(in_day / 60 % 60),
                          (uint16_t)(in_day % 60), (uint16_t)(microseconds / 1000)};
    memcpy(out, fields, sizeof fields);
    return BLF_OK;
}

/* --- the file header ---------------------------------------------------------------------------------------- */
static BlfStatus pack_header(const BlfWriter *writer, uint64_t file_size, uint8_t out[FILE_HEADER_SIZE]) {
    uint16_t start[8], stop[8];
    BlfStatus status = systemtime(writer->has_start, writer->start, start);
    if (status == BLF_OK) status = systemtime(writer->has_stop, writer->stop, stop);
    if (status != BLF_OK) return status;
    if (writer->object_count > UINT32_MAX) return BLF_EFIELD;
    static const uint8_t versions[8] = {APPLICATION_ID, 0, 0, 0, 2, 6, 8, 1};
    memset(out, 0, FILE_HEADER_SIZE);
    memcpy(out, "LOGG", 4);
    put32(out + 4, FILE_HEADER_SIZE);
    memcpy(out + 8, versions, sizeof versions);
    put64(out + 16, file_size);
    put64(out + 24, writer->uncompressed_size);
    put32(out + 32, (uint32_t)writer->object_count);
    put32(out + 36, 0); /* count of objects read */
    for (int i = 0; i < 8; i++) {
        put16(out + 40 + 2 * i, start[i]);
        put16(out + 56 + 2 * i, stop[i]);
    }
    return BLF_OK;
}

static BlfStatus write_header(BlfWriter *writer, uint64_t file_size) {
    uint8_t header[FILE_HEADER_SIZE];
    BlfStatus status = pack_header(writer, file_size, header);
    return status != BLF_OK ? status : write_bytes(writer->file, header, sizeof header);
}

/* --- objects ------------------------------------------------------------------------------------------------ */

/* python-can's len2dlc. */
static int64_t len2dlc(int64_t length) {
    static const int64_t lengths[16] = {0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64};
    if (length <= 8) return length;
    for (int dlc = 0; dlc < 16; dlc++)
        if (lengths[dlc] >= length) return dlc;
    return 15;
}

static int fits(int64_t value, int64_t max) { return value >= 0 && value <= max; }

/* The "Ns" struct field: the first `size` bytes of the payload, zero-padded. */
static void put_data(uint8_t *out, size_t size, const BlfFrame *frame) {
    size_t n = frame->length < size ? frame->length : size;
    if (n) memcpy(out, frame->data, n);
}

/* The object's data (after its header) as on_message_received packs it; BLF_EFIELD where struct.pack fails. */
static BlfStatus encode(const BlfFrame *frame, uint8_t out[MAX_OBJECT_DATA], size_t *size, uint32_t *type) {
    int64_t can_id = frame->arbitration_id | ((frame->flags & BLF_EXTENDED) ? (int64_t)CAN_MSG_EXT : 0);
    uint32_t flags = ((frame->flags & BLF_REMOTE) ? REMOTE_FLAG : 0) | ((frame->flags & BLF_TX) ? DIR_FLAG : 0);
    int is_error = (frame->flags & BLF_ERROR) != 0, is_fd = !is_error && (frame->flags & BLF_FD);
    int64_t dlc = is_error || is_fd ? len2dlc(frame->dlc) : frame->dlc;
    if (!fits(frame->channel, 0xFFFF) || !fits(can_id, UINT32_MAX) || !fits(dlc, 0xFF)) return BLF_EFIELD;
    if (is_fd && frame->length > 0xFF) return BLF_EFIELD;
    memset(out, 0, MAX_OBJECT_DATA);
    put16(out, (uint32_t)frame->channel);
    if (is_error) {
        out[10] = (uint8_t)dlc; /* length, flags, ecc, position before it are 0 */
        put32(out + 16, (uint32_t)can_id);
        put_data(out + 24, 8, frame);
        *size = CAN_ERROR_EXT_SIZE, *type = CAN_ERROR_EXT;
    } else if (is_fd) {
        out[2] = (uint8_t)flags, out[3] = (uint8_t)dlc;
        put32(out + 4, (uint32_t)can_id);
        out[13] = (uint8_t)(FD_EDL | ((frame->flags & BLF_BRS) ? FD_BRS : 0) | ((frame->flags & BLF_ESI) ? FD_ESI : 0));
        out[14] = (uint8_t)frame->length;
        put_data(out + 20, 64, frame);
        *size = CAN_FD_MSG_SIZE, *type = CAN_FD_MESSAGE;
    } else {
        out[2] = (uint8_t)flags, out[3] = (uint8_t)dlc;
        put32(out + 4, (uint32_t)can_id);
        put_data(out + 8, 8, frame);
        *size = CAN_MSG_SIZE, *type = CAN_MESSAGE;
    }
    return BLF_OK;
}

/* The object's timestamp in ns since the start, as _add_object computes it (and updating start and stop as it
   does, in its order, also when it then fails). */
static BlfStatus object_time(BlfWriter *writer, double timestamp, uint64_t *ns) {
    if (!writer->has_start) {
        double ms = timestamp * 1000; /* int(timestamp * 1000) / 1000: truncated to the ms */
        if (isnan(ms)) return BLF_ENAN;
        if (isinf(ms)) return BLF_EINF;
        writer->start = trunc(ms) / 1000;
        writer->has_start = 1;
    }
    writer->stop = timestamp;
    writer->has_stop = 1;
    double delta = (timestamp - writer->start) * 1e9; /* int(...) then max(..., 0) packed as "Q" */
    if (isnan(delta)) return BLF_ENAN;
    if (isinf(delta)) return BLF_EINF;
    delta = trunc(delta);
    if (delta >= 18446744073709551616.0) return BLF_EFIELD;
    *ns = delta > 0 ? (uint64_t)delta : 0;
    return BLF_OK;
}

static BlfStatus reserve(uint8_t **bytes, size_t *capacity, size_t needed) {
    if (needed <= *capacity) return BLF_OK;
    size_t grown = *capacity * 2 > needed ? *capacity * 2 : needed;
    uint8_t *moved = realloc(*bytes, grown);
    if (!moved) return BLF_ENOMEM;
    *bytes = moved, *capacity = grown;
    return BLF_OK;
}

static BlfStatus append_object(BlfWriter *writer, uint32_t type, const uint8_t *data, size_t size, uint64_t ns) {
    size_t padding = size % 4, object_size = OBJ_HEADER_BASE + OBJ_HEADER_V1 + size;
    BlfStatus status = reserve(&writer->buffer, &writer->capacity, writer->buffered + object_size + padding);
    if (status != BLF_OK) return status;
    uint8_t *out = writer->buffer + writer->buffered;
    memcpy(out, "LOBJ", 4);
    put16(out + 4, OBJ_HEADER_BASE + OBJ_HEADER_V1);
    put16(out + 6, 1); /* header version */
    put32(out + 8, (uint32_t)object_size);
    put32(out + 12, type);
    put32(out + 16, TIME_ONE_NANS);
    put32(out + 20, 0); /* client index, object version */
    put64(out + 24, ns);
    memcpy(out + 32, data, size);
    memset(out + 32 + size, 0, padding);
    writer->buffered += object_size + padding;
    writer->object_count += 1;
    return BLF_OK;
}

BlfStatus blf_write(BlfWriter *writer, const BlfFrame *frame) {
    if (!writer->file) return BLF_ECLOSED;
    uint8_t data[MAX_OBJECT_DATA];
    size_t size;
    uint32_t type;
    uint64_t ns;
    BlfStatus status = encode(frame, data, &size, &type);
    if (status == BLF_OK) status = object_time(writer, frame->timestamp, &ns);
    if (status == BLF_OK) status = append_object(writer, type, data, size, ns);
    if (status == BLF_OK && writer->buffered >= writer->max_container) status = blf_flush(writer);
    return status;
}

/* --- containers --------------------------------------------------------------------------------------------- */
static BlfStatus deflate_into(BlfWriter *writer, size_t size, const uint8_t **out, size_t *out_size) {
    if (!writer->compression_level) { /* python-can: "if not self.compression_level": stored as is */
        *out = writer->buffer, *out_size = size;
        return BLF_OK;
    }
    uLongf bound = compressBound((uLong)size);
    BlfStatus status = reserve(&writer->deflated, &writer->deflated_capacity, bound);
    if (status != BLF_OK) return status;
    /* compress2 = deflateInit (15 window bits, memLevel 8, default strategy) + deflate(Z_FINISH): what Python's
       zlib.compress(data, level) does, with the same libz */
    if (compress2(writer->deflated, &bound, writer->buffer, (uLong)size, writer->compression_level) != Z_OK)
        return BLF_EZLIB;
    *out = writer->deflated, *out_size = bound;
    return BLF_OK;
}

BlfStatus blf_flush(BlfWriter *writer) {
    if (!writer->file) return BLF_OK;
    if (!writer->buffered) return BLF_OK;
    size_t size = writer->buffered < writer->max_container ? writer->buffered : writer->max_container;
    const uint8_t *data;
    size_t data_size;
    BlfStatus status = deflate_into(writer, size, &data, &data_size);
    if (status != BLF_OK) return status;
    size_t object_size = OBJ_HEADER_BASE + CONTAINER_HEADER + data_size;
    uint8_t header[OBJ_HEADER_BASE + CONTAINER_HEADER] = {0};
    static const uint8_t padding[4] = {0};
    memcpy(header, "LOBJ", 4);
    put16(header + 4, OBJ_HEADER_BASE);
    put16(header + 6, 1);
    put32(header + 8, (uint32_t)object_size);
    put32(header + 12, LOG_CONTAINER);
    put16(header + 16, writer->compression_level ? ZLIB_DEFLATE : NO_COMPRESSION);
    put32(header + 24, (uint32_t)size);
    status = write_bytes(writer->file, header, sizeof header);
    if (status == BLF_OK) status = write_bytes(writer->file, data, data_size);
    if (status == BLF_OK) status = write_bytes(writer->file, padding, object_size % 4); /* sic: size % 4 */
    /* the tail goes to the next container (python-can keeps it even when the write failed) */
    memmove(writer->buffer, writer->buffer + size, writer->buffered - size);
    writer->buffered -= size;
    if (status == BLF_OK) writer->uncompressed_size += OBJ_HEADER_BASE + CONTAINER_HEADER + size;
    return status;
}

/* --- open and close ----------------------------------------------------------------------------------------- */
BlfStatus blf_open(BlfWriter *writer, const char *path, int compression_level, size_t max_container) {
    memset(writer, 0, sizeof *writer);
    if (compression_level < -1 || compression_level > 9) return BLF_EZLIB;
    writer->compression_level = compression_level;
    writer->max_container = max_container ? max_container : BLF_MAX_CONTAINER_SIZE;
    writer->uncompressed_size = FILE_HEADER_SIZE;
    if (reserve(&writer->buffer, &writer->capacity, writer->max_container + MAX_OBJECT) != BLF_OK)
        return BLF_ENOMEM;
    writer->file = fopen(path, "wb");
    if (!writer->file) {
        int saved = errno;
        blf_discard(writer);
        errno = saved;
        return BLF_EIO;
    }
    BlfStatus status = write_header(writer, FILE_HEADER_SIZE);
    if (status != BLF_OK) {
        int saved = errno;
        blf_discard(writer);
        errno = saved;
    }
    return status;
}

static BlfStatus finish(BlfWriter *writer) {
    BlfStatus status = blf_flush(writer);
    if (status != BLF_OK) return status;
    off_t size = ftello(writer->file);
    if (size < 0) return BLF_EIO;
    uint8_t header[FILE_HEADER_SIZE];
    status = pack_header(writer, (uint64_t)size, header); /* a time it cannot convert: placeholder header kept */
    if (status != BLF_OK) return status;
    if (fseeko(writer->file, 0, SEEK_SET) != 0) return BLF_EIO;
    return write_bytes(writer->file, header, sizeof header);
}

BlfStatus blf_close(BlfWriter *writer) {
    if (!writer->file) return BLF_OK;
    BlfStatus status = finish(writer);
    int saved = errno;
    if (fclose(writer->file) != 0 && status == BLF_OK) {
        status = BLF_EIO;
        saved = errno;
    }
    writer->file = NULL;
    blf_discard(writer);
    errno = saved;
    return status;
}

void blf_discard(BlfWriter *writer) {
    if (writer->file) fclose(writer->file);
    free(writer->buffer);
    free(writer->deflated);
    writer->file = NULL;
    writer->buffer = writer->deflated = NULL;
    writer->buffered = writer->capacity = writer->deflated_capacity = 0;
}
