/* The serialized FMU state of every native block: a versioned header, the
 * payload, a checksum.  Only bytes this FMU wrote are accepted: the header
 * names the format, its version and the FMU's GUID and gives the payload
 * length; the checksum (FNV-1a, 64 bits, over header and payload) catches
 * truncation and corruption.  The payload is plain numbers, never code or
 * pointers; the layer checks its length and flags before using it.
 *
 *   offset  size  field
 *   0       8     magic "SLFMSTAT"
 *   8       4     format version (SF_VERSION), little-endian
 *   12      4     header length (SF_HEADER), little-endian
 *   16      40    the FMU's GUID, NUL-padded
 *   56      8     payload length, little-endian
 *   64      n     payload
 *   64 + n  8     FNV-1a 64 of bytes 0 .. 64 + n - 1, little-endian
 */
#ifndef SLFM_STATE_FORMAT_H
#define SLFM_STATE_FORMAT_H

#include <stddef.h>
#include <stdint.h>

#define SF_VERSION 2u /* 2: the payload holds the mode */
#define SF_HEADER 64u
#define SF_GUID_LEN 40u

/* bytes needed for a payload of n bytes */
size_t sf_size(size_t payload_len);

/* write header and checksum around the payload already at bytes + SF_HEADER */
void sf_seal(unsigned char *bytes, const char *guid, size_t payload_len);

/* check header and checksum; on success *payload points into bytes.  On
 * failure -1 and why[] says what is wrong. */
int sf_open(const unsigned char *bytes, size_t size, const char *guid, const unsigned char **payload,
            size_t *payload_len, char *why, size_t why_len);

/* little-endian fields of the payload */
void sf_put_u32(unsigned char *p, uint32_t v);
void sf_put_u64(unsigned char *p, uint64_t v);
void sf_put_f64(unsigned char *p, double v);
uint32_t sf_get_u32(const unsigned char *p);
uint64_t sf_get_u64(const unsigned char *p);
double sf_get_f64(const unsigned char *p);

uint64_t sf_fnv1a64(const unsigned char *p, size_t n);

#endif
