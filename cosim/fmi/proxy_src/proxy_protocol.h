/*
 * proxy_protocol.h - the wire format between the FMI 2.0 shim (proxy_shim.c,
 * loaded by the host as the FMU's binary) and the server (proxy_server.c, a
 * child process that loads the real binary).
 *
 * One AF_UNIX stream socket per instance. The shim sends a request frame and
 * waits; the server answers with any number of LOG frames (the FMU's logger
 * calls made during the request, already formatted) and one REPLY frame:
 *
 *     frame   = u32 kind_or_op, u32 length, length bytes of payload
 *     REPLY   = i32 fmi2Status, then the results of the function
 *     LOG     = i32 fmi2Status, string category, string message
 *     string  = u32 length (PROXY_NULL_STRING for NULL), bytes (no terminator)
 *
 * Numbers travel as their native bytes (both ends run on the same machine), so
 * a double arrives bit for bit. The payload of each operation is written and
 * read in the order of the C function's arguments; see the two files.
 */
#ifndef PROXY_PROTOCOL_H
#define PROXY_PROTOCOL_H

#include <errno.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/types.h>

#define PROXY_NULL_STRING 0xFFFFFFFFu

#ifndef MSG_NOSIGNAL /* macOS: the shim sets SO_NOSIGPIPE on its socket instead */
#define MSG_NOSIGNAL 0
#endif

enum proxy_op {
    OP_INSTANTIATE = 1, OP_FREE_INSTANCE, OP_SET_DEBUG_LOGGING, OP_SETUP_EXPERIMENT,
    OP_ENTER_INITIALIZATION_MODE, OP_EXIT_INITIALIZATION_MODE, OP_TERMINATE, OP_RESET,
    OP_GET_REAL, OP_GET_INTEGER, OP_GET_BOOLEAN, OP_GET_STRING,
    OP_SET_REAL, OP_SET_INTEGER, OP_SET_BOOLEAN, OP_SET_STRING,
    OP_GET_FMU_STATE, OP_SET_FMU_STATE, OP_FREE_FMU_STATE, OP_SERIALIZED_FMU_STATE_SIZE,
    OP_SERIALIZE_FMU_STATE, OP_DESERIALIZE_FMU_STATE, OP_GET_DIRECTIONAL_DERIVATIVE,
    OP_SET_REAL_INPUT_DERIVATIVES, OP_GET_REAL_OUTPUT_DERIVATIVES, OP_DO_STEP, OP_CANCEL_STEP,
    OP_GET_STATUS, OP_GET_REAL_STATUS, OP_GET_INTEGER_STATUS, OP_GET_BOOLEAN_STATUS, OP_GET_STRING_STATUS,
    OP_COUNT
};

enum proxy_kind { KIND_REPLY = 1000, KIND_LOG = 1001 };

/* ------------------------------------------------------------------ growable byte buffer */
typedef struct {
    unsigned char *data;
    size_t len, cap, pos; /* pos: read cursor */
    int bad;              /* a read ran past the end, or an allocation failed */
} pbuf;

static int pbuf_reserve(pbuf *b, size_t extra)
{
    size_t need = b->len + extra;
    if (need <= b->cap)
        return 1;
    size_t cap = b->cap ? b->cap : 256;
    while (cap < need)
        cap *= 2;
    unsigned char *d = (unsigned char *)realloc(b->data, cap);
    if (!d) {
        b->bad = 1;
        return 0;
    }
    b->data = d;
    b->cap = cap;
    return 1;
}

static void pbuf_put(pbuf *b, const void *p, size_t n)
{
    if (n == 0 || !pbuf_reserve(b, n))
        return;
    memcpy(b->data + b->len, p, n);
    b->len += n;
}

static void pbuf_u32(pbuf *b, uint32_t x) { pbuf_put(b, &x, sizeof x); }
static void pbuf_i32(pbuf *b, int32_t x) { pbuf_put(b, &x, sizeof x); }
static void pbuf_u64(pbuf *b, uint64_t x) { pbuf_put(b, &x, sizeof x); }
static void pbuf_f64(pbuf *b, double x) { pbuf_put(b, &x, sizeof x); }

static void pbuf_str(pbuf *b, const char *s)
{
    if (!s) {
        pbuf_u32(b, PROXY_NULL_STRING);
        return;
    }
    size_t n = strlen(s);
    pbuf_u32(b, (uint32_t)n);
    pbuf_put(b, s, n);
}

/* start a frame: the length is patched by pbuf_end_frame */
static void pbuf_begin_frame(pbuf *b, uint32_t kind)
{
    b->len = 0;
    b->pos = 0;
    b->bad = 0;
    pbuf_u32(b, kind);
    pbuf_u32(b, 0);
}

static void pbuf_end_frame(pbuf *b)
{
    if (b->len >= 8) {
        uint32_t n = (uint32_t)(b->len - 8);
        memcpy(b->data + 4, &n, sizeof n);
    }
}

static const void *pbuf_get(pbuf *b, size_t n)
{
    if (b->bad || b->pos + n > b->len) {
        b->bad = 1;
        return NULL;
    }
    const void *p = b->data + b->pos;
    b->pos += n;
    return p;
}

/* pbuf_get_u32, _i32, _u64, _f64: the next value, or 0 (and b->bad) past the end */
#define PBUF_GETTER(NAME, TYPE)                 \
    static TYPE NAME(pbuf *b)                   \
    {                                           \
        TYPE x = 0;                             \
        const void *p = pbuf_get(b, sizeof x);  \
        if (p)                                  \
            memcpy(&x, p, sizeof x);            \
        return x;                               \
    }
PBUF_GETTER(pbuf_get_u32, uint32_t)
PBUF_GETTER(pbuf_get_i32, int32_t)
PBUF_GETTER(pbuf_get_u64, uint64_t)
PBUF_GETTER(pbuf_get_f64, double)
#undef PBUF_GETTER

/* copies n elements of `size` bytes into out (which may be unaligned-safe memory) */
static void pbuf_get_array(pbuf *b, void *out, size_t n, size_t size)
{
    const void *p = pbuf_get(b, n * size);
    if (p && n)
        memcpy(out, p, n * size);
}

/* a string read as a malloc'ed, NUL-terminated copy (NULL for a NULL string or on a
 * failed read: then b->bad is set) */
static char *pbuf_dup_str(pbuf *b)
{
    uint32_t n = pbuf_get_u32(b);
    if (b->bad || n == PROXY_NULL_STRING)
        return NULL;
    const char *p = (const char *)pbuf_get(b, n);
    if (!p)
        return NULL;
    char *s = (char *)malloc((size_t)n + 1);
    if (!s) {
        b->bad = 1;
        return NULL;
    }
    memcpy(s, p, n);
    s[n] = 0;
    return s;
}

/* ------------------------------------------------------------------ socket I/O */
/* 1 on success, 0 on end of file, -1 on error (errno set; EAGAIN: the receive timeout) */
static int proxy_read_full(int fd, void *p, size_t n)
{
    unsigned char *c = (unsigned char *)p;
    while (n) {
        ssize_t r = recv(fd, c, n, 0);
        if (r == 0)
            return 0;
        if (r < 0) {
            if (errno == EINTR)
                continue;
            return -1;
        }
        c += r;
        n -= (size_t)r;
    }
    return 1;
}

static int proxy_write_full(int fd, const void *p, size_t n)
{
    const unsigned char *c = (const unsigned char *)p;
    while (n) {
        ssize_t r = send(fd, c, n, MSG_NOSIGNAL);
        if (r < 0) {
            if (errno == EINTR)
                continue;
            return -1;
        }
        c += r;
        n -= (size_t)r;
    }
    return 1;
}

/* reads one frame into b (kind in *kind, the payload from b->pos = 0); same return values
 * as proxy_read_full */
static int proxy_read_frame(int fd, pbuf *b, uint32_t *kind)
{
    uint32_t head[2];
    int r = proxy_read_full(fd, head, sizeof head);
    if (r <= 0)
        return r;
    b->len = 0;
    b->pos = 0;
    b->bad = 0;
    if (!pbuf_reserve(b, (size_t)head[1] + 1)) {
        errno = ENOMEM;
        return -1;
    }
    if (head[1]) {
        r = proxy_read_full(fd, b->data, head[1]);
        if (r <= 0)
            return r;
    }
    b->len = head[1];
    b->data[b->len] = 0;
    *kind = head[0];
    return 1;
}

#endif
