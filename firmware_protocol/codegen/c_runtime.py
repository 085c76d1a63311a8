"""The schema-independent half of the firmware's C source: bit packing, rounding, CRC-16, COBS, frames.

It mirrors :mod:`~firmware_protocol.wire.scaling`, :mod:`~firmware_protocol.wire.crc`,
:mod:`~firmware_protocol.wire.cobs` and :mod:`~firmware_protocol.wire.serial_frame` step by step; the
golden-vector test compiles it and holds it to the same bytes and integers as the Python side.
"""

from __future__ import annotations

__all__ = ["RUNTIME"]

RUNTIME = r"""
static void put_bits(uint8_t *data, unsigned start, unsigned bits, uint32_t value)
{
    unsigned i;
    for (i = 0u; i < bits; ++i) {
        unsigned bit = start + i;
        if ((value >> i) & 1u) {
            data[bit >> 3] = (uint8_t)(data[bit >> 3] | (1u << (bit & 7u)));
        }
    }
}

static uint32_t get_bits(const uint8_t *data, unsigned start, unsigned bits)
{
    uint32_t value = 0u;
    unsigned i;
    for (i = 0u; i < bits; ++i) {
        unsigned bit = start + i;
        value |= (uint32_t)(((unsigned)data[bit >> 3] >> (bit & 7u)) & 1u) << i;
    }
    return value;
}

static int32_t sign_extend(uint32_t raw, unsigned bits)
{
    uint32_t sign = 1u << (bits - 1u);
    if (raw & sign) {
        return (int32_t)(raw - sign) - (int32_t)(sign - 1u) - 1;
    }
    return (int32_t)raw;
}

int colony_to_code(double value, double scale, double offset, int32_t min_code, int32_t max_code, int32_t *code)
{
    double x;
    double rest;
    int64_t whole;
    if (value - value != 0.0) { /* NaN or infinity */
        *code = 0;
        return COLONY_ERR_NOT_FINITE;
    }
    x = (value - offset) / scale;
    if (x >= (double)max_code + 0.5) {
        *code = max_code;
        return COLONY_SATURATED;
    }
    if (x <= (double)min_code - 0.5) {
        *code = min_code;
        return COLONY_SATURATED;
    }
    whole = (int64_t)x; /* truncates toward zero */
    rest = x - (double)whole;
    if (rest >= 0.5) {
        whole += 1;
    } else if (rest <= -0.5) {
        whole -= 1;
    }
    *code = (int32_t)whole;
    return COLONY_OK;
}

double colony_from_code(int32_t code, double scale, double offset)
{
    return (double)code * scale + offset;
}

uint16_t colony_crc16(const uint8_t *data, size_t length, uint16_t crc)
{
    size_t i;
    unsigned bit;
    for (i = 0u; i < length; ++i) {
        crc = (uint16_t)(crc ^ ((uint16_t)data[i] << 8));
        for (bit = 0u; bit < 8u; ++bit) {
            crc = (uint16_t)((crc & 0x8000u) ? (((unsigned)crc << 1) ^ 0x1021u) : ((unsigned)crc << 1));
        }
    }
    return crc;
}

uint8_t colony_payload_crc8(unsigned can_id, const uint8_t *payload, size_t length)
{
    uint8_t crc = 0xFFu;
    size_t i;
    unsigned bit;
    uint8_t head[2];
    head[0] = (uint8_t)(can_id & 0xFFu);
    head[1] = (uint8_t)((can_id >> 8) & 0xFFu);
    for (i = 0u; i < 2u + length - 1u; ++i) {
        crc = (uint8_t)(crc ^ (i < 2u ? head[i] : payload[i - 2u]));
        for (bit = 0u; bit < 8u; ++bit) {
            crc = (uint8_t)((crc & 0x80u) ? (((unsigned)crc << 1) ^ 0x2Fu) : ((unsigned)crc << 1));
        }
    }
    return (uint8_t)(crc ^ 0xFFu);
}

size_t colony_cobs_encode(uint8_t *out, const uint8_t *data, size_t length)
{
    size_t code_at = 0u;
    size_t written = 1u;
    uint8_t code = 1u;
    size_t i;
    for (i = 0u; i < length; ++i) {
        if (data[i] == 0u) {
            out[code_at] = code;
            code_at = written++;
            code = 1u;
        } else {
            out[written++] = data[i];
            if (++code == 0xFFu) {
                out[code_at] = code;
                code_at = written++;
                code = 1u;
            }
        }
    }
    out[code_at] = code;
    return written;
}

int colony_cobs_decode(uint8_t *out, size_t size, const uint8_t *in, size_t length)
{
    size_t index = 0u;
    size_t written = 0u;
    if (length == 0u) {
        return COLONY_ERR_FRAMING;
    }
    while (index < length) {
        size_t code = in[index];
        size_t end = index + code;
        size_t i;
        if (code == 0u || end > length) {
            return COLONY_ERR_FRAMING;
        }
        for (i = index + 1u; i < end; ++i) {
            if (in[i] == 0u || written >= size) {
                return COLONY_ERR_FRAMING;
            }
            out[written++] = in[i];
        }
        index = end;
        if (code != 0xFFu && index < length) {
            if (written >= size) {
                return COLONY_ERR_FRAMING;
            }
            out[written++] = 0u;
        }
    }
    return (int)written;
}

int colony_frame_encode(uint8_t *out, size_t size, unsigned kind, unsigned robot_id, uint16_t frame_seq,
                        const uint8_t *payload, size_t length)
{
    uint8_t raw[COLONY_FRAME_HEADER + COLONY_MAX_PAYLOAD + COLONY_FRAME_CRC];
    size_t total = COLONY_FRAME_HEADER + length;
    size_t encoded;
    uint16_t crc;
    if (colony_payload_length(kind) != (int)length) {
        return COLONY_ERR_LENGTH;
    }
    if (size < total + COLONY_FRAME_CRC + 2u) {
        return COLONY_ERR_LENGTH;
    }
    if (robot_id > COLONY_MAX_ROBOT_ID || (kind == COLONY_KIND_EMERGENCY_STOP) != (robot_id == COLONY_BROADCAST_ID)) {
        return COLONY_ERR_INVALID;
    }
    raw[0] = (uint8_t)COLONY_PROTOCOL_VERSION;
    raw[1] = (uint8_t)kind;
    raw[2] = (uint8_t)robot_id;
    raw[3] = (uint8_t)(frame_seq & 0xFFu);
    raw[4] = (uint8_t)(frame_seq >> 8);
    memcpy(raw + COLONY_FRAME_HEADER, payload, length);
    crc = colony_crc16(raw, total, 0xFFFFu);
    raw[total] = (uint8_t)(crc >> 8);
    raw[total + 1u] = (uint8_t)(crc & 0xFFu);
    encoded = colony_cobs_encode(out, raw, total + COLONY_FRAME_CRC);
    out[encoded] = 0u;
    return (int)(encoded + 1u);
}

int colony_frame_decode(colony_frame_t *frame, const uint8_t *in, size_t length)
{
    uint8_t raw[COLONY_FRAME_HEADER + COLONY_MAX_PAYLOAD + COLONY_FRAME_CRC];
    int decoded;
    size_t body;
    int expected;
    if (length > COLONY_MAX_FRAME) {
        return COLONY_ERR_FRAMING;
    }
    decoded = colony_cobs_decode(raw, sizeof raw, in, length);
    if (decoded < (int)(COLONY_FRAME_HEADER + COLONY_FRAME_CRC)) {
        return COLONY_ERR_FRAMING;
    }
    body = (size_t)decoded - COLONY_FRAME_CRC;
    expected = colony_payload_length(raw[1]);
    /* The length first: a CRC without final XOR also checks a frame with zero bytes appended. */
    if (raw[0] == COLONY_PROTOCOL_VERSION && expected >= 0 && body - COLONY_FRAME_HEADER != (size_t)expected) {
        return COLONY_ERR_LENGTH;
    }
    if (colony_crc16(raw, body, 0xFFFFu) != (uint16_t)((raw[body] << 8) | raw[body + 1u])) {
        return COLONY_ERR_CHECKSUM;
    }
    if (raw[0] != COLONY_PROTOCOL_VERSION) {
        return COLONY_ERR_VERSION;
    }
    if (expected < 0) {
        return COLONY_ERR_UNKNOWN;
    }
    if ((raw[1] == COLONY_KIND_EMERGENCY_STOP) != (raw[2] == COLONY_BROADCAST_ID)) {
        return COLONY_ERR_UNKNOWN;
    }
    if (body - COLONY_FRAME_HEADER != (size_t)expected) {
        return COLONY_ERR_LENGTH;
    }
    if (raw[2] > COLONY_MAX_ROBOT_ID) {
        return COLONY_ERR_INVALID;
    }
    frame->version = raw[0];
    frame->kind = raw[1];
    frame->robot_id = raw[2];
    frame->frame_seq = (uint16_t)(raw[3] | (raw[4] << 8));
    frame->length = (uint8_t)expected;
    memcpy(frame->payload, raw + COLONY_FRAME_HEADER, (size_t)expected);
    return COLONY_OK;
}
"""
