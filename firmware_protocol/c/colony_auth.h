/* Keyed BLAKE2s (RFC 7693) truncated to 4 bytes: the MAC of SecureCommand and SecureRelease.
 *
 * colony_auth_tag(key, data, n) equals Python's
 *     int.from_bytes(hashlib.blake2s(data, key=key, digest_size=4).digest(), "little")
 * (firmware_protocol/wire/auth.py). Portable C99: no heap, no division, no floating point.
 */

#ifndef COLONY_AUTH_H
#define COLONY_AUTH_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define COLONY_AUTH_KEY_BYTES 16u
#define COLONY_AUTH_TAG_BYTES 4u

uint32_t colony_auth_tag(const uint8_t key[COLONY_AUTH_KEY_BYTES], const uint8_t *data, size_t length);

#ifdef __cplusplus
}
#endif

#endif /* COLONY_AUTH_H */
