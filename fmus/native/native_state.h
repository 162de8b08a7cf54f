/*
 * native_state.h - FMU states of the native FMUs, shared by the FMI 2.0 layer (fmi2_native.c)
 * and the FMI 3.0 layer (fmi3_native.c); included after native_vars.h (Values, MODEL_GUID,
 * MODEL_IDENTIFIER_STR).
 *
 * In memory a state is a NativeState (the layer's mode and time, one flag of the layer's own,
 * every value) followed by the model's plain-data state. Serialized, it is a SerialHeader
 * followed by those bytes:
 *
 *   magic "STWCSTAT", format version, the header's size, the FMU's model identifier and
 *   GUID, the payload's size, and the FNV-1a 64-bit hash of the payload.
 *
 * Deserializing checks every one of them, then the payload's own magic and mode, and
 * refuses anything else with a reason (the layer logs it and returns Error); it creates a
 * new state and leaves the instance as it was. The layout is this machine's (byte order,
 * sizes): a state moves between instances of the same FMU binary, which is what the FMI
 * standard promises, not between machines.
 */
#ifndef STEWART_NATIVE_STATE_H
#define STEWART_NATIVE_STATE_H

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define NATIVE_STATE_MAGIC 0x5354434Eu /* "NCTS": an in-memory state of this layer */
#define NATIVE_SERIAL_FORMAT 1u        /* bump when NativeState or SerialHeader changes */
#define NATIVE_ID_BYTES 64

typedef struct {
    uint32_t magic;
    int32_t mode;  /* the layer's mode (its state machine) */
    int32_t flag;  /* the layer's own: model exchange's event mode (1) or continuous-time mode (0) */
    int32_t pad;
    double time;
    Values v;
    /* followed by the model's state */
} NativeState;

typedef struct {
    char magic[8];  /* "STWCSTAT", no terminator */
    uint32_t format;
    uint32_t header_bytes;
    char model[NATIVE_ID_BYTES];  /* MODEL_IDENTIFIER_STR, zero-padded */
    char guid[NATIVE_ID_BYTES];   /* MODEL_GUID, zero-padded */
    uint64_t payload_bytes;       /* sizeof(NativeState) + the model's state */
    uint64_t checksum;            /* FNV-1a 64 of the payload */
} SerialHeader;

static const char NATIVE_SERIAL_MAGIC[8] = {'S', 'T', 'W', 'C', 'S', 'T', 'A', 'T'};

static inline size_t native_state_bytes(size_t model_bytes) { return sizeof(NativeState) + model_bytes; }

static inline size_t native_serial_bytes(size_t model_bytes)
{
    return sizeof(SerialHeader) + native_state_bytes(model_bytes);
}

static inline uint64_t native_fnv1a64(const unsigned char *p, size_t n)
{
    uint64_t h = 1469598103934665603ull;
    for (size_t i = 0; i < n; i++) {
        h ^= p[i];
        h *= 1099511628211ull;
    }
    return h;
}

static inline void native_id(char out[NATIVE_ID_BYTES], const char *text)
{
    memset(out, 0, NATIVE_ID_BYTES);
    strncpy(out, text, NATIVE_ID_BYTES - 1);
}

/* Fill `st` (allocated here when NULL) with the instance's state; NULL when out of memory. */
static inline NativeState *native_state_save(NativeState *st, int mode, int flag, double time, const Values *v,
                                      const unsigned char *model, size_t model_bytes)
{
    if (!st) st = (NativeState *)malloc(native_state_bytes(model_bytes));
    if (!st) return NULL;
    memset(st, 0, sizeof *st);
    st->magic = NATIVE_STATE_MAGIC;
    st->mode = (int32_t)mode;
    st->flag = (int32_t)flag;
    st->time = time;
    memcpy(&st->v, v, sizeof *v);
    memcpy((unsigned char *)(st + 1), model, model_bytes);
    return st;
}

/* 1 if `st` is a state of this layer whose mode is one of 0 .. n_modes - 1; else 0 with the reason in why. */
static inline int native_state_valid(const NativeState *st, int n_modes, char *why, size_t n)
{
    if (!st) {
        snprintf(why, n, "the state is NULL");
        return 0;
    }
    if (st->magic != NATIVE_STATE_MAGIC) {
        snprintf(why, n, "not a state of this FMU (no %s state header)", MODEL_IDENTIFIER_STR);
        return 0;
    }
    if (st->mode < 0 || st->mode >= n_modes || (st->flag != 0 && st->flag != 1)) {
        snprintf(why, n, "the state holds an unknown mode (%d, %d)", (int)st->mode, (int)st->flag);
        return 0;
    }
    return 1;
}

/* Copy a valid state's values and model state into the instance's (mode, flag and time are the caller's). */
static inline void native_state_restore(const NativeState *st, Values *v, unsigned char *model, size_t model_bytes)
{
    memcpy(v, &st->v, sizeof *v);
    memcpy(model, (const unsigned char *)(st + 1), model_bytes);
}

/* Write the serialized form of `st` into out (native_serial_bytes(model_bytes) bytes). */
static inline void native_serialize(const NativeState *st, size_t model_bytes, unsigned char *out)
{
    SerialHeader h;
    memset(&h, 0, sizeof h);
    memcpy(h.magic, NATIVE_SERIAL_MAGIC, sizeof h.magic);
    h.format = NATIVE_SERIAL_FORMAT;
    h.header_bytes = (uint32_t)sizeof h;
    native_id(h.model, MODEL_IDENTIFIER_STR);
    native_id(h.guid, MODEL_GUID);
    h.payload_bytes = native_state_bytes(model_bytes);
    h.checksum = native_fnv1a64((const unsigned char *)st, native_state_bytes(model_bytes));
    memcpy(out, &h, sizeof h);
    memcpy(out + sizeof h, st, native_state_bytes(model_bytes));
}

/* A new state from serialized bytes, or NULL with the reason in why (nothing else is touched). */
static inline NativeState *native_deserialize(const unsigned char *bytes, size_t size, size_t model_bytes, int n_modes,
                                       NativeState *reuse, char *why, size_t n)
{
    SerialHeader h;
    char id[NATIVE_ID_BYTES];
    const size_t payload = native_state_bytes(model_bytes);
    if (!bytes || size < sizeof h) {
        snprintf(why, n, "%zu bytes are too few for a serialized state (its header alone is %zu)", size, sizeof h);
        return NULL;
    }
    memcpy(&h, bytes, sizeof h);
    if (memcmp(h.magic, NATIVE_SERIAL_MAGIC, sizeof h.magic) != 0) {
        snprintf(why, n, "not a serialized state of a stewart-cosim native FMU (no STWCSTAT header)");
        return NULL;
    }
    if (h.format != NATIVE_SERIAL_FORMAT || h.header_bytes != sizeof h) {
        snprintf(why, n, "serialized in format %u (header of %u bytes); this FMU reads format %u (%zu bytes)",
                 (unsigned)h.format, (unsigned)h.header_bytes, NATIVE_SERIAL_FORMAT, sizeof h);
        return NULL;
    }
    native_id(id, MODEL_IDENTIFIER_STR);
    h.model[NATIVE_ID_BYTES - 1] = 0;
    h.guid[NATIVE_ID_BYTES - 1] = 0;
    if (memcmp(h.model, id, NATIVE_ID_BYTES) != 0) {
        snprintf(why, n, "a state of the FMU %s, not of %s", h.model, MODEL_IDENTIFIER_STR);
        return NULL;
    }
    native_id(id, MODEL_GUID);
    if (memcmp(h.guid, id, NATIVE_ID_BYTES) != 0) {
        snprintf(why, n, "a state of another build of %s (GUID %s, this one is %s)", MODEL_IDENTIFIER_STR, h.guid,
                 MODEL_GUID);
        return NULL;
    }
    if (h.payload_bytes != payload || size != sizeof h + payload) {
        snprintf(why, n, "%zu bytes with a payload of %llu; a state of this FMU is %zu bytes (payload %zu)", size,
                 (unsigned long long)h.payload_bytes, sizeof h + payload, payload);
        return NULL;
    }
    if (native_fnv1a64(bytes + sizeof h, payload) != h.checksum) {
        snprintf(why, n, "the bytes were altered: their checksum does not match the header's");
        return NULL;
    }
    NativeState probe;
    memcpy(&probe, bytes + sizeof h, sizeof probe);
    if (!native_state_valid(&probe, n_modes, why, n)) return NULL;
    NativeState *st = reuse ? reuse : (NativeState *)malloc(payload);
    if (!st) {
        snprintf(why, n, "out of memory");
        return NULL;
    }
    memcpy(st, bytes + sizeof h, payload);
    return st;
}

#endif
