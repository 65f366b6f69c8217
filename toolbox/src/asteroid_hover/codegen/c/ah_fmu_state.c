/* FMU states of the native FMUs (hand-written; see ah_fmu.h): the instance's list of the
 * states it handed out, their header (magic, GUID, size), serialising, and deserialising with
 * every field checked. */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ah_fmu.h"

enum { C_GET_STATE, C_SET_STATE, C_FREE_STATE, C_STATE_SIZE, C_SERIALISE, C_DESERIALISE, C_N };
/* The calls by their FMI 2.0 and FMI 3.0 names. */
static const char *const CALL[2][C_N] = {
    {"getFMUstate", "setFMUstate", "freeFMUstate", "serializedFMUstateSize", "serializeFMUstate",
     "deSerializeFMUstate"},
    {"getFMUState", "setFMUState", "freeFMUState", "serializedFMUStateSize", "serializeFMUState",
     "deserializeFMUState"},
};

static int v3(const AhInstance *in) { return in->fmi_version == 3; }
static const char *call(const AhInstance *in, int c) { return CALL[v3(in)][c]; }

/* ------------------------------------------------------------------ FMU state */
/* An FMU state: a header that names the model, FMI version, build and layout, then the state. */
typedef struct {
    uint32_t magic;             /* state_magic(): "AH", P (plant) or C (controller), 2 or 3 */
    uint32_t size;              /* sizeof(AhSaved) */
    char guid[64];              /* AH_GUID, NUL-terminated */
    AhState s;
} AhSaved;

#define AH_MAGIC(kind, version) (0x41480000u | ((uint32_t)(kind) << 8) | (uint32_t)('0' + (version)))
#ifdef AH_PLANT
#define AH_KIND 'P'
#else
#define AH_KIND 'C'
#endif
static const char FOREIGN[] = "not an FMU state of this instance (freed, or from another instance or FMU)";

static uint32_t state_magic(const AhInstance *in) { return AH_MAGIC(AH_KIND, v3(in) ? 3 : 2); }

static int find_state(const AhInstance *in, const void *state)
{
    for (size_t i = 0; i < in->n_states; i++) if (in->states[i] == state) return (int)i;
    return -1;
}

/* The instance's own state behind the pointer, or NULL (logged): a pointer not in the list is
 * never read. */
static AhSaved *own_state(AhInstance *in, int c, const void *state, const char *consequence)
{
    if (state == NULL || find_state(in, state) < 0) {
        ah_log(in, AH_ERROR, "%s: %s: %s; %s", in->name, call(in, c), state == NULL ? "the FMU state is NULL" : FOREIGN,
               consequence);
        return NULL;
    }
    AhSaved *saved = (AhSaved *)state;
    if (saved->magic != state_magic(in) || saved->size != sizeof *saved || strcmp(saved->guid, AH_GUID) != 0) {
        ah_log(in, AH_ERROR, "%s: %s: the FMU state's header was overwritten; %s", in->name, call(in, c), consequence);
        return NULL;
    }
    return saved;
}

/* A new state block in the instance's list (its header set), or NULL (logged). */
static AhSaved *new_state(AhInstance *in, int c)
{
    if (in->n_states == in->cap_states) {
        size_t cap = in->cap_states ? 2 * in->cap_states : 4;
        void **grown = realloc(in->states, cap * sizeof *grown);
        if (grown == NULL) {
            ah_refuse(in, call(in, c), "out of memory");
            return NULL;
        }
        in->states = grown;
        in->cap_states = cap;
    }
    AhSaved *saved = calloc(1, sizeof *saved);
    if (saved == NULL) {
        ah_refuse(in, call(in, c), "out of memory");
        return NULL;
    }
    saved->magic = state_magic(in);
    saved->size = (uint32_t)sizeof *saved;
    snprintf(saved->guid, sizeof saved->guid, "%s", AH_GUID);
    in->states[in->n_states++] = saved;
    return saved;
}

AhStatus ah_state_get(AhInstance *in, void **state)
{
    if (state == NULL) return ah_refuse(in, call(in, C_GET_STATE), "the place for the FMU state is NULL");
    AhSaved *saved = *state == NULL ? new_state(in, C_GET_STATE)
        : own_state(in, C_GET_STATE, *state, "pass NULL for a new one");
    if (saved == NULL) return AH_ERROR;
    saved->s = in->s;
    *state = saved;
    return AH_OK;
}

AhStatus ah_state_set(AhInstance *in, void *state)
{
    AhSaved *saved = own_state(in, C_SET_STATE, state, "ignored, the instance is unchanged");
    if (saved == NULL) return AH_ERROR;
    in->s = saved->s;
    in->s.outputs_valid = 0;   /* recomputed: the reason for a missing value with them */
    in->fault[0] = 0;
    return AH_OK;
}

AhStatus ah_state_free(AhInstance *in, void **state)
{
    if (state == NULL || *state == NULL) return AH_OK;
    if (own_state(in, C_FREE_STATE, *state, "not freed") == NULL) return AH_ERROR;
    int i = find_state(in, *state);
    in->states[i] = in->states[--in->n_states];
    free(*state);
    *state = NULL;
    return AH_OK;
}

AhStatus ah_state_size(AhInstance *in, void *state, size_t *size)
{
    if (size == NULL) return ah_refuse(in, call(in, C_STATE_SIZE), "the place for the size is NULL");
    if (own_state(in, C_STATE_SIZE, state, "no size") == NULL) return AH_ERROR;
    *size = sizeof(AhSaved);
    return AH_OK;
}

AhStatus ah_state_serialise(AhInstance *in, void *state, unsigned char *out, size_t n)
{
    AhSaved *saved = own_state(in, C_SERIALISE, state, "nothing written");
    if (saved == NULL) return AH_ERROR;
    if (out == NULL || n < sizeof *saved) {
        ah_log(in, AH_ERROR, "%s: %s: the buffer holds %zu bytes, the state needs %zu (%s); nothing written",
               in->name, call(in, C_SERIALISE), out == NULL ? (size_t)0 : n, sizeof *saved, call(in, C_STATE_SIZE));
        return AH_ERROR;
    }
    memcpy(out, saved, sizeof *saved);
    return AH_OK;
}

/* ---- deserialising: every field checked against what this instance could have made */
static int flag_ok(int x) { return x == 0 || x == 1; }

#define BAD(...) do { snprintf(why, len, __VA_ARGS__); return -1; } while (0)

/* The fields that do not depend on the component: 0, or -1 with why. */
static int check_fields(const AhState *c, char *why, size_t len)
{
    if (c->phase < AH_INSTANTIATED || c->phase > AH_TERMINATED) BAD("phase %d is none of 0-3", c->phase);
    if (!flag_ok(c->built) || !flag_ok(c->failed) || !flag_ok(c->outputs_valid)) BAD("a flag is neither 0 nor 1");
    if (!isfinite(c->start_time) || !isfinite(c->time)) BAD("the start time or the time is not finite");
    if (memchr(c->failure, 0, sizeof c->failure) == NULL) BAD("the failure message is not terminated");
    for (int i = 0; i < AH_NV; i++) {
        double x = c->v[i];
        int type = ah_variables[i].type;
        if (type == AH_TYPE_INTEGER && !(x == floor(x) && x >= -2147483648.0 && x <= 2147483647.0))
            BAD("%s (an Integer) holds %g", ah_variables[i].name, x);
        if (type == AH_TYPE_BOOLEAN && !(x == 0.0 || x == 1.0)) BAD("%s (a Boolean) holds %g", ah_variables[i].name, x);
    }
    if (c->phase == AH_STEPPING && !c->built) BAD("stepping without a component");
    return 0;
}

/* The component of a built state: its derived data equal those the parameters give (rebuilt in
 * ref), its own data valid.  0, or -1 with why. */
static int check_component(const AhState *c, const AhState *ref, char *why, size_t len)
{
    if (c->failed != ref->failed || strcmp(c->failure, ref->failure) != 0)
        BAD("its parameters %s", ref->failed ? "are invalid, the state says they are not" : "do not give its failure");
    if (c->failed) return 0;
#ifdef AH_PLANT
    const AhPlant *p = &c->pl, *q = &ref->pl;
    if (memcmp(&p->ref, &q->ref, sizeof p->ref) != 0) BAD("the reference (z_e, constants) is not its parameters'");
    if (memcmp(&p->ode, &q->ode, offsetof(AhDop853, h)) != 0) BAD("the integrator's tolerances are not its parameters'");
    if (memcmp(p->u, q->u, sizeof p->u) != 0) BAD("the held inputs are not its input variables");
    if (p->field != q->field) BAD("the gravity field is not its parameters'");
    if (p->forced != q->forced || p->sun_input != q->sun_input || memcmp(p->env, q->env, sizeof p->env) != 0)
        BAD("the forces beyond gravity are not its parameters'");
    if (!ah_all_finite(p->z, 18) || !isfinite(p->t)) BAD("the plant state is not 18 finite numbers at a finite time");
    if (!(isnan(p->ode.h) || (isfinite(p->ode.h) && p->ode.h > 0.0))) BAD("the integrator's next step is invalid");
    if (!(isnan(p->ode.h) || (p->ode.err_old >= AH_ERR_OLD_FLOOR && p->ode.err_old < 1.0)))
        BAD("the integrator's last accepted error is invalid");
    const double *count = &p->count.nfev;
    for (int i = 0; i < 5; i++) if (!(isfinite(count[i]) && count[i] >= 0.0)) BAD("a work counter is invalid");
#else
    const AhController *p = &c->ctl, *q = &ref->ctl;
    if (memcmp(&p->ref, &q->ref, sizeof p->ref) != 0) BAD("the reference (z_e, constants) is not its parameters'");
    if (memcmp(p->g, q->g, sizeof p->g) != 0 || p->law != q->law) BAD("the gains are not its parameters'");
    if (p->field != q->field) BAD("the gravity field is not its parameters'");
    if (!flag_ok(p->have_x) || (p->have_x && p->law != AH_LAW_ROBUST)) BAD("the observer flag is invalid");
    if (p->have_x && !ah_all_finite(p->x, AH_N_ROBUST_STATES)) BAD("the observers' states are not finite");
#endif
    return 0;
}

static int check_state(AhInstance *in, AhState *c, char *why, size_t len)
{
    if (check_fields(c, why, len) != 0) return -1;
    if (c->built) {
        AhInstance *tmp = malloc(sizeof *tmp);
        if (tmp == NULL) BAD("out of memory");
        *tmp = *in;
        tmp->log = NULL;
        tmp->s = *c;
        tmp->s.built = 0;
        ah_ensure_built(tmp);
        int bad = check_component(c, &tmp->s, why, len);
        free(tmp);
        if (bad) return -1;
    } else {   /* rebuilt before any use: nothing of it is kept */
#ifdef AH_PLANT
        memset(&c->pl, 0, sizeof c->pl);
#else
        memset(&c->ctl, 0, sizeof c->ctl);
#endif
    }
    c->outputs_valid = 0;
    return 0;
}
#undef BAD

AhStatus ah_state_deserialise(AhInstance *in, const unsigned char *bytes, size_t n, void **state)
{
    const char *what = call(in, C_DESERIALISE);
    if (state == NULL) return ah_refuse(in, what, "the place for the FMU state is NULL");
    char why[AH_MSG] = "";
    AhSaved *c = malloc(sizeof *c);
    if (c == NULL) return ah_refuse(in, what, "out of memory");
    memset(c, 0, sizeof *c);
    size_t head = offsetof(AhSaved, s);
    if (bytes != NULL && n >= head) memcpy(c, bytes, head);
    uint32_t m = c->magic, others[4] = {AH_MAGIC('P', 2), AH_MAGIC('P', 3), AH_MAGIC('C', 2), AH_MAGIC('C', 3)};
    int foreign = 0;
    for (int i = 0; i < 4; i++) foreign |= m == others[i] && m != state_magic(in);
    if (bytes == NULL || n < head || (m != state_magic(in) && !foreign))
        snprintf(why, sizeof why, "the bytes are not a serialised FMU state");
    else if (foreign)
        snprintf(why, sizeof why, "the bytes are a state of another FMU");
    else if (memchr(c->guid, 0, sizeof c->guid) == NULL || strcmp(c->guid, AH_GUID) != 0)
        snprintf(why, sizeof why, "the bytes are a state of another build of this FMU");
    else if (c->size != sizeof *c || n != sizeof *c)
        snprintf(why, sizeof why, "the bytes are %zu, a state of this FMU is %zu", n, sizeof *c);
    else {
        memcpy(c, bytes, sizeof *c);
#ifdef AH_PLANT
        /* the field pointer is the serialising instance's: this instance's own field (or none) stands for it,
         * and must be what the parameters give (checked below); the bytes' pointer is never read */
        c->s.pl.field = c->s.pl.field != NULL ? in->field : NULL;
#endif
        char field[AH_MSG / 2];
        if (check_state(in, &c->s, field, sizeof field) != 0) snprintf(why, sizeof why, "corrupt state: %s", field);
    }
    if (why[0]) {
        free(c);
        ah_log(in, AH_ERROR, "%s: %s: %s; refused", in->name, what, why);
        return AH_ERROR;
    }
    /* *state: reused if it is one of this instance's states (a foreign pointer is left alone) */
    AhSaved *saved = *state != NULL && find_state(in, *state) >= 0 ? (AhSaved *)*state : new_state(in, C_DESERIALISE);
    if (saved != NULL) {
        saved->s = c->s;
        *state = saved;
    }
    free(c);
    return saved != NULL ? AH_OK : AH_ERROR;
}
