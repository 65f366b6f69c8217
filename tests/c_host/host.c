/* A minimal native FMI 2.0 co-simulation host: the FMI headers and dlopen/LoadLibrary only.
 *
 *   host run  CONFIG N     the closed loop plant + controller for N steps of 1 s (zero-order
 *                          hold, Gauss-Seidel), then the final plant state, one number a line
 *   host fuzz CONFIG TRIALS  one fresh instance per trial line; for every call: "status logs"
 *
 * CONFIG: plant library, plant GUID, controller library, controller GUID, then the value
 * references: the plant's 6 inputs T, F and 18 state outputs, the controller's 18 state
 * inputs and 6 outputs T, F (one per line). */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#ifdef _WIN32
#include <windows.h>
#define LOAD(p) (void *)LoadLibraryA(p)
#define SYM(h, n) (void *)GetProcAddress((HMODULE)(h), n)
#else
#include <dlfcn.h>
#define LOAD(p) dlopen(p, RTLD_NOW | RTLD_LOCAL)
#define SYM(h, n) dlsym(h, n)
#endif
#include "fmi2Functions.h"

typedef struct {
    void *lib;
    char guid[256];
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2TerminateTYPE *terminate;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2DoStepTYPE *do_step;
    fmi2GetFMUstateTYPE *get_state;
    fmi2SetFMUstateTYPE *set_state;
    fmi2FreeFMUstateTYPE *free_state;
} Fmu;

static int n_logs = 0;
static int quiet = 0;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    (void)env; (void)category;
    n_logs++;
    if (!quiet) fprintf(stderr, "[%d] %s: %s\n", (int)status, name, message);
}

static const fmi2CallbackFunctions CALLBACKS = {logger, calloc, free, NULL, NULL};

static void *need(void *lib, const char *name)
{
    void *f = SYM(lib, name);
    if (f == NULL) { fprintf(stderr, "missing %s\n", name); exit(2); }
    return f;
}

static void load(Fmu *f, const char *path, const char *guid)
{
    f->lib = LOAD(path);
    if (f->lib == NULL) { fprintf(stderr, "cannot load %s\n", path); exit(2); }
    snprintf(f->guid, sizeof f->guid, "%s", guid);
    f->instantiate = need(f->lib, "fmi2Instantiate");
    f->free_instance = need(f->lib, "fmi2FreeInstance");
    f->setup = need(f->lib, "fmi2SetupExperiment");
    f->enter = need(f->lib, "fmi2EnterInitializationMode");
    f->exit_init = need(f->lib, "fmi2ExitInitializationMode");
    f->terminate = need(f->lib, "fmi2Terminate");
    f->set_real = need(f->lib, "fmi2SetReal");
    f->get_real = need(f->lib, "fmi2GetReal");
    f->set_integer = need(f->lib, "fmi2SetInteger");
    f->set_boolean = need(f->lib, "fmi2SetBoolean");
    f->do_step = need(f->lib, "fmi2DoStep");
    f->get_state = need(f->lib, "fmi2GetFMUstate");
    f->set_state = need(f->lib, "fmi2SetFMUstate");
    f->free_state = need(f->lib, "fmi2FreeFMUstate");
}

static char *line(FILE *in, char *buf, int n)
{
    if (!fgets(buf, n, in)) { fprintf(stderr, "short config\n"); exit(2); }
    buf[strcspn(buf, "\r\n")] = 0;
    return buf;
}

static Fmu fmus[2];
static fmi2ValueReference vr_u[6], vr_z[18], vr_cz[18], vr_cu[6];

static void read_config(const char *path)
{
    char a[1024], b[256];
    FILE *in = fopen(path, "r");
    if (in == NULL) { fprintf(stderr, "cannot read %s\n", path); exit(2); }
    for (int i = 0; i < 2; i++) {
        line(in, a, sizeof a);
        line(in, b, sizeof b);
        load(&fmus[i], a, b);
    }
    for (int i = 0; i < 6; i++) vr_u[i] = (fmi2ValueReference)atol(line(in, a, sizeof a));
    for (int i = 0; i < 18; i++) vr_z[i] = (fmi2ValueReference)atol(line(in, a, sizeof a));
    for (int i = 0; i < 18; i++) vr_cz[i] = (fmi2ValueReference)atol(line(in, a, sizeof a));
    for (int i = 0; i < 6; i++) vr_cu[i] = (fmi2ValueReference)atol(line(in, a, sizeof a));
    fclose(in);
}

static fmi2Component start(Fmu *f, const char *name)
{
    fmi2Component c = f->instantiate(name, fmi2CoSimulation, f->guid, "", &CALLBACKS, fmi2False, fmi2True);
    if (c == NULL) { fprintf(stderr, "instantiate failed\n"); exit(3); }
    return c;
}

#define OK(call) do { fmi2Status s_ = (call); if (s_ != fmi2OK) { fprintf(stderr, "%s: %d\n", #call, s_); exit(4); } } while (0)

static int run(int n)
{
    fmi2Component p = start(&fmus[0], "plant"), c = start(&fmus[1], "controller");
    Fmu *P = &fmus[0], *C = &fmus[1];
    OK(P->setup(p, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    OK(C->setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    OK(P->enter(p)); OK(C->enter(c));
    OK(P->exit_init(p)); OK(C->exit_init(c));
    double z[18], u[6], t = 0.0, h = 1.0;
    for (int k = 0; k < n; k++) {
        OK(P->get_real(p, vr_z, 18, z));
        OK(C->set_real(c, vr_cz, 18, z));
        OK(C->get_real(c, vr_cu, 6, u));
        OK(P->set_real(p, vr_u, 6, u));
        OK(P->do_step(p, t, h, fmi2True));
        OK(C->do_step(c, t, h, fmi2True));
        t += h;
    }
    OK(P->get_real(p, vr_z, 18, z));
    for (int i = 0; i < 18; i++) printf("%.17g\n", z[i]);
    P->terminate(p); C->terminate(c);
    P->free_instance(p); C->free_instance(c);
    return 0;
}

/* One trial a line: "<model 0|1> <op> [args] ; <op> [args] ; ...".  Ops: i (setup + enter
 * initialisation), x (exit initialisation), sr/si/sb VR VALUE (set Real/Integer/Boolean), g VR
 * (getReal), d T H (doStep), t (terminate), S (get + set + free the FMU state).  Values are C
 * strtod strings ("nan", "inf", "1e308", "0x1p-3").  Output: per op "status logs"; a trial a line. */
static int fuzz(const char *path)
{
    char buf[4096];
    FILE *in = fopen(path, "r");
    if (in == NULL) return 2;
    quiet = 1;
    int trial = 0;
    while (fgets(buf, sizeof buf, in)) {
        int model = buf[0] - '0';
        Fmu *F = &fmus[model];
        char name[32];
        snprintf(name, sizeof name, "trial%d", trial++);
        fmi2Component c = start(F, name);
        char *save = NULL;
        for (char *op = strtok_r(buf + 1, ";\n", &save); op; op = strtok_r(NULL, ";\n", &save)) {
            char kind[4] = "";
            char a[64] = "", b[64] = "";
            int before = n_logs;
            fmi2Status st = fmi2OK;
            sscanf(op, " %3s %63s %63s", kind, a, b);
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(a, NULL, 10);
            if (!strcmp(kind, "i")) {
                st = F->setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
                if (st == fmi2OK) st = F->enter(c);
            } else if (!strcmp(kind, "x")) st = F->exit_init(c);
            else if (!strcmp(kind, "sr")) { double v = strtod(b, NULL); st = F->set_real(c, &vr, 1, &v); }
            else if (!strcmp(kind, "si")) { fmi2Integer v = (fmi2Integer)strtol(b, NULL, 10); st = F->set_integer(c, &vr, 1, &v); }
            else if (!strcmp(kind, "sb")) { fmi2Boolean v = strtol(b, NULL, 10) != 0; st = F->set_boolean(c, &vr, 1, &v); }
            else if (!strcmp(kind, "g")) { double v; st = F->get_real(c, &vr, 1, &v); }
            else if (!strcmp(kind, "d")) st = F->do_step(c, strtod(a, NULL), strtod(b, NULL), fmi2True);
            else if (!strcmp(kind, "t")) st = F->terminate(c);
            else if (!strcmp(kind, "S")) {
                fmi2FMUstate s = NULL;
                st = F->get_state(c, &s);
                if (st == fmi2OK) st = F->set_state(c, s);
                F->free_state(c, &s);
            } else st = (fmi2Status)9;
            printf("%d %d ", (int)st, n_logs - before);
        }
        printf("\n");
        fflush(stdout);
        F->free_instance(c);
    }
    fclose(in);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc != 4) { fprintf(stderr, "usage: host run CONFIG N | host fuzz CONFIG TRIALS\n"); return 2; }
    read_config(argv[2]);
    if (!strcmp(argv[1], "run")) return run(atoi(argv[3]));
    if (!strcmp(argv[1], "fuzz")) return fuzz(argv[3]);
    return 2;
}
