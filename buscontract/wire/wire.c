/* Exact CAN frame lengths: the header bit by bit, the payload a byte at a time through the CRC-15 and stuffing
 * tables (the tables are the hot path's reason to exist), the CRC sequence bit by bit. */
#include "wire.h"

#define CLASSIC_TAIL_BITS 13 /* CRC delimiter, ACK slot, ACK delimiter, EOF (7), intermission (3) */
#define FD_TAIL_BITS 12      /* after an FD frame's CRC delimiter: ACK slot and delimiter, EOF, intermission */
#define CRC15_POLY 0x4599u
#define CRC15_MASK 0x7FFFu

/* Stuffing state = 4 * (value of the last bit on the wire) + (length of its run - 1), run 1..4; NO_RUN before
 * SOF, whose bit starts the first run. */
#define NO_RUN (-1)

typedef struct {
    uint8_t count;     /* stuff bits inserted within the byte */
    uint8_t state;     /* state after it */
    uint8_t trailing;  /* whether a stuff bit follows its last bit */
} StuffEntry;

static uint16_t crc15_table[256];
static StuffEntry stuff_table[8][256];
static int tables_ready;

/* One bit onto the wire: the stuff bits it causes (0 or 1) and the new state. */
static int stuff_step(int *state, int bit) {
    if (*state == NO_RUN || (*state >> 2) != bit) {
        *state = 4 * bit;
        return 0;
    }
    if ((*state & 3) == 3) { /* the fifth equal bit: a stuff bit of the other value starts a new run */
        *state = 4 * (1 - bit);
        return 1;
    }
    *state += 1;
    return 0;
}

static uint16_t crc15_bit(uint16_t reg, int bit) {
    int feedback = ((reg >> 14) & 1) ^ bit;
    reg = (uint16_t)((reg << 1) & CRC15_MASK);
    return feedback ? (uint16_t)(reg ^ CRC15_POLY) : reg;
}

void wire_init(void) {
    if (tables_ready) return;
    for (int byte = 0; byte < 256; byte++) {
        uint16_t reg = 0;
        for (int i = 7; i >= 0; i--) reg = crc15_bit(reg, (byte >> i) & 1);
        crc15_table[byte] = reg; /* the register after the byte, from zero: linear, so it composes below */
        for (int start = 0; start < 8; start++) {
            int state = start, count = 0, inserted = 0;
            for (int i = 7; i >= 0; i--) {
                inserted = stuff_step(&state, (byte >> i) & 1);
                count += inserted;
            }
            stuff_table[start][byte] = (StuffEntry){(uint8_t)count, (uint8_t)state, (uint8_t)inserted};
        }
    }
    tables_ready = 1;
}

/* A bit string being put on the wire: its CRC-15 register, stuffing state and stuff bits so far. */
typedef struct {
    uint16_t crc;
    int state;
    long stuff;
    int trailing; /* whether the last bit put caused a stuff bit */
} Wire;

static void put_bits(Wire *wire, uint64_t value, int count) {
    for (int i = count - 1; i >= 0; i--) {
        int bit = (int)((value >> i) & 1);
        wire->crc = crc15_bit(wire->crc, bit);
        wire->trailing = stuff_step(&wire->state, bit);
        wire->stuff += wire->trailing;
    }
}

static void put_bytes(Wire *wire, const uint8_t *data, size_t length) {
    for (size_t i = 0; i < length; i++) {
        /* CRC-15 a byte at a time: the register's top 8 bits meet the byte (width 15 = 8 + 7) */
        wire->crc = (uint16_t)(((wire->crc << 8) & CRC15_MASK) ^ crc15_table[((wire->crc >> 7) ^ data[i]) & 0xFF]);
        const StuffEntry *entry = &stuff_table[wire->state][data[i]];
        wire->stuff += entry->count;
        wire->state = entry->state;
        wire->trailing = entry->trailing;
    }
}

static WireError check_id(uint32_t can_id, int extended) {
    uint32_t limit = extended ? (1u << 29) : (1u << 11);
    return can_id < limit ? NULL : (extended ? "id does not fit a 29-bit identifier"
                                             : "id does not fit an 11-bit identifier");
}

/* SOF..DLC of a classic data frame as one bit string (at most 39 bits): its value and length. */
static int classic_header(uint32_t can_id, unsigned dlc, int extended, uint64_t *value) {
    if (extended) { /* SOF, base id, SRR, IDE, id extension, RTR, r1, r0, DLC */
        *value = ((uint64_t)(can_id >> 18) << 27) | (3ull << 25) | ((uint64_t)(can_id & 0x3FFFF) << 7) | dlc;
        return 1 + 11 + 2 + 18 + 3 + 4;
    }
    *value = ((uint64_t)can_id << 7) | dlc; /* SOF, id, RTR, IDE, r0, DLC */
    return 1 + 11 + 3 + 4;
}

WireError wire_classic_frame_bits(uint32_t can_id, const uint8_t *data, size_t length, int extended, long *bits) {
    if (length > 8) return "classic CAN carries at most 8 data bytes";
    WireError error = check_id(can_id, extended);
    if (error) return error;
    uint64_t header;
    int header_bits = classic_header(can_id, (unsigned)length, extended, &header);
    Wire wire = {0, NO_RUN, 0, 0};
    put_bits(&wire, header, header_bits);
    put_bytes(&wire, data, length);
    uint16_t crc = wire.crc;
    for (int i = 14; i >= 0; i--) { /* the CRC sequence is stuffed, and not part of its own CRC */
        wire.trailing = stuff_step(&wire.state, (crc >> i) & 1);
        wire.stuff += wire.trailing;
    }
    *bits = header_bits + 8 * (long)length + 15 + wire.stuff + CLASSIC_TAIL_BITS;
    return NULL;
}

static int fd_dlc(size_t length) {
    static const uint8_t lengths[16] = {0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64};
    for (int code = 0; code < 16; code++) {
        if (lengths[code] == length) return code;
    }
    return -1;
}

/* SOF..BRS of an FD frame: SOF, id (base, SRR, IDE, extension), RRS, IDE (11-bit only), FDF, res, BRS. */
static int fd_arbitration(uint32_t can_id, int extended, int brs, uint64_t *value) {
    uint64_t tail = 4u | (unsigned)(brs != 0); /* FDF recessive, res dominant, BRS */
    if (extended) {
        *value = ((uint64_t)(can_id >> 18) << 24) | (3ull << 22) | ((uint64_t)(can_id & 0x3FFFF) << 4) | tail;
        return 1 + 11 + 2 + 18 + 1 + 3;
    }
    *value = ((uint64_t)can_id << 5) | tail;
    return 1 + 11 + 2 + 3;
}

WireError wire_fd_frame_bits(uint32_t can_id, const uint8_t *data, size_t length, int extended, int brs,
                             long *nominal, long *data_phase) {
    int dlc = fd_dlc(length);
    if (dlc < 0) return "an FD payload is 0-8, 12, 16, 20, 24, 32, 48 or 64 bytes";
    WireError error = check_id(can_id, extended);
    if (error) return error;
    uint64_t head;
    int head_bits = fd_arbitration(can_id, extended, brs, &head);
    Wire wire = {0, NO_RUN, 0, 0};
    put_bits(&wire, head, head_bits);
    long head_stuff = wire.stuff;
    int head_trailing = wire.trailing;
    wire.stuff = 0;
    put_bits(&wire, (uint64_t)dlc, 5); /* ESI (error active, dominant) and DLC */
    put_bytes(&wire, data, length);
    /* A stuff bit right after BRS is sent at the data rate; none follows the last data bit (the CRC field's fixed
     * stuff bit takes its place). The CRC-17/21 value does not change the length: it is not computed. */
    long data_stuff = head_trailing + wire.stuff - wire.trailing;
    int crc_width = length <= 16 ? 17 : 21;
    int fixed_stuff = 1 + (4 + crc_width) / 4;
    *nominal = head_bits + head_stuff - head_trailing + FD_TAIL_BITS;
    *data_phase = 5 + 8 * (long)length + data_stuff + 4 + crc_width + fixed_stuff + 1;
    return NULL;
}
