#include "state_format.h"

#include <stdio.h>
#include <string.h>

static const unsigned char MAGIC[8] = {'S', 'L', 'F', 'M', 'S', 'T', 'A', 'T'};

void sf_put_u32(unsigned char *p, uint32_t v)
{
    for (int k = 0; k < 4; k++) p[k] = (unsigned char)(v >> (8 * k));
}

void sf_put_u64(unsigned char *p, uint64_t v)
{
    for (int k = 0; k < 8; k++) p[k] = (unsigned char)(v >> (8 * k));
}

void sf_put_f64(unsigned char *p, double v)
{
    uint64_t u;
    memcpy(&u, &v, sizeof u);
    sf_put_u64(p, u);
}

uint32_t sf_get_u32(const unsigned char *p)
{
    uint32_t v = 0;
    for (int k = 3; k >= 0; k--) v = (v << 8) | p[k];
    return v;
}

uint64_t sf_get_u64(const unsigned char *p)
{
    uint64_t v = 0;
    for (int k = 7; k >= 0; k--) v = (v << 8) | p[k];
    return v;
}

double sf_get_f64(const unsigned char *p)
{
    uint64_t u = sf_get_u64(p);
    double v;
    memcpy(&v, &u, sizeof v);
    return v;
}

uint64_t sf_fnv1a64(const unsigned char *p, size_t n)
{
    uint64_t h = 0xcbf29ce484222325ULL;
    for (size_t k = 0; k < n; k++) {
        h ^= p[k];
        h *= 0x100000001b3ULL;
    }
    return h;
}

size_t sf_size(size_t payload_len) { return SF_HEADER + payload_len + 8; }

void sf_seal(unsigned char *bytes, const char *guid, size_t payload_len)
{
    memcpy(bytes, MAGIC, sizeof MAGIC);
    sf_put_u32(bytes + 8, SF_VERSION);
    sf_put_u32(bytes + 12, SF_HEADER);
    memset(bytes + 16, 0, SF_GUID_LEN);
    size_t g = strlen(guid);
    memcpy(bytes + 16, guid, g < SF_GUID_LEN ? g : SF_GUID_LEN);
    sf_put_u64(bytes + 56, (uint64_t)payload_len);
    sf_put_u64(bytes + SF_HEADER + payload_len, sf_fnv1a64(bytes, SF_HEADER + payload_len));
}

int sf_open(const unsigned char *bytes, size_t size, const char *guid, const unsigned char **payload,
            size_t *payload_len, char *why, size_t why_len)
{
    if (size < SF_HEADER + 8 || memcmp(bytes, MAGIC, sizeof MAGIC) != 0) {
        snprintf(why, why_len, "%lu bytes that are not a serialized state of an slfm native FMU",
                 (unsigned long)size);
        return -1;
    }
    uint32_t version = sf_get_u32(bytes + 8), header = sf_get_u32(bytes + 12);
    if (version != SF_VERSION || header != SF_HEADER) {
        snprintf(why, why_len, "state format version %u, this FMU reads version %u", (unsigned)version,
                 (unsigned)SF_VERSION);
        return -1;
    }
    char want[SF_GUID_LEN];
    memset(want, 0, sizeof want);
    size_t g = strlen(guid);
    memcpy(want, guid, g < SF_GUID_LEN ? g : SF_GUID_LEN);
    if (memcmp(bytes + 16, want, SF_GUID_LEN) != 0) {
        char got[SF_GUID_LEN + 1];
        memcpy(got, bytes + 16, SF_GUID_LEN);
        got[SF_GUID_LEN] = '\0';
        for (char *q = got; *q; q++)
            if (*q < 0x20 || *q > 0x7e) *q = '?';
        snprintf(why, why_len, "state of the FMU with GUID %s, not of this one (%s)", got, guid);
        return -1;
    }
    uint64_t n = sf_get_u64(bytes + 56);
    if (n != (uint64_t)(size - SF_HEADER - 8)) {
        /* %lu, not %zu or %llu: some Windows C runtimes lack those */
        snprintf(why, why_len, "state of %lu bytes, its header announces %lu payload bytes: truncated or padded",
                 (unsigned long)size, (unsigned long)n);
        return -1;
    }
    if (sf_get_u64(bytes + SF_HEADER + n) != sf_fnv1a64(bytes, SF_HEADER + (size_t)n)) {
        snprintf(why, why_len, "state checksum does not match: the bytes were altered");
        return -1;
    }
    *payload = bytes + SF_HEADER;
    *payload_len = (size_t)n;
    return 0;
}
