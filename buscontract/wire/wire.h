/* CAN frame lengths on the wire (ISO 11898-1), exact: stuff bits counted with the CRC computed, for classic and
 * CAN FD data frames. Plain C with no Python in it, so the compiled step kernel can use it as well; the Python
 * reference it is held to is buscontract/frame_bits.py. */
#ifndef BUSCONTRACT_WIRE_H
#define BUSCONTRACT_WIRE_H

#include <stddef.h>
#include <stdint.h>

/* Why a frame has no length, or NULL. */
typedef const char *WireError;

/* Fill the CRC-15 and stuffing tables; call once before the functions below (idempotent). */
void wire_init(void);

/* Bits of a classic data frame, stuff bits and the 3-bit intermission included, in *bits. */
WireError wire_classic_frame_bits(uint32_t can_id, const uint8_t *data, size_t length, int extended, long *bits);

/* Bits of an FD data frame at the nominal rate (SOF..BRS with its stuff bits, ACK..intermission) and in the data
 * phase (ESI..CRC delimiter); without BRS the caller runs both at the nominal rate. */
WireError wire_fd_frame_bits(uint32_t can_id, const uint8_t *data, size_t length, int extended, int brs,
                             long *nominal, long *data_phase);

#endif
