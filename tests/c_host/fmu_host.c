/*
 * Minimal FMI 2.0 co-simulation host: the "plain C tool" a user embeds the aero FMU in.
 *
 *   fmu_host UNZIPPED_DIR MODEL_ID GUID N_STEPS STEP_SIZE [options]
 *     --param VR=VALUE      fmi2SetReal in initialization mode only (parameters)
 *     --set VR=VALUE        fmi2SetReal in initialization mode and before every step
 *     --get VR              fmi2GetReal after the last step; printed as "VR VALUE"
 *     --keep-loaded         do not dlclose the FMU library before returning from main
 *     --logging-off         fmi2Instantiate with loggingOn = fmi2False (errors must
 *                           still reach log_message, FMI 2.0 section 2.1.5)
 *
 * Only the plain FMI 2.0 C API is used: dlopen, fmi2Instantiate, fmi2SetupExperiment,
 * fmi2Enter/ExitInitializationMode, fmi2SetReal, fmi2DoStep, fmi2GetReal, fmi2Terminate,
 * fmi2FreeInstance, dlclose. Exit status 0 only if every call returned fmi2OK/fmi2Warning.
 *
 * Exit at the end: pythonfmu's library runs the embedded interpreter on a worker thread
 * and finalizes it when the C++ runtime destroys the library's globals in exit(). The
 * library has STB_GNU_UNIQUE symbols, so dlclose does not unload it (dlclose is called
 * anyway, as a well-behaved host does; --keep-loaded skips it). With pythonfmu 0.7.0's
 * binary as shipped, that exit aborts ("free(): corrupted unsorted chunks" in numpy's
 * libgfortran); the aefmu build fixes the cause in the FMU's copy of the binary. See
 * docs/third_party_fmu.md.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;

typedef struct {
    void (*logger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*Instantiate_t)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                       const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef fmi2Status (*SetupExperiment_t)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real,
                                        fmi2Boolean, fmi2Real);
typedef fmi2Status (*Component_t)(fmi2Component);
typedef fmi2Status (*SetReal_t)(fmi2Component, const fmi2ValueReference *, size_t,
                                const fmi2Real *);
typedef fmi2Status (*GetReal_t)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
typedef fmi2Status (*DoStep_t)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef void (*FreeInstance_t)(fmi2Component);

static void log_message(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    (void)env;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s %d %s] ", instance ? instance : "?", (int)status,
            category ? category : "");
    vfprintf(stderr, message ? message : "", args);
    fprintf(stderr, "\n");
    va_end(args);
}

static void *symbol(void *lib, const char *name)
{
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "fmu_host: missing symbol %s: %s\n", name, dlerror());
        exit(2);
    }
    return f;
}

#define CHECK(call, what)                                                         \
    do {                                                                          \
        fmi2Status s_ = (call);                                                   \
        if (s_ > fmi2Warning) {                                                   \
            fprintf(stderr, "fmu_host: %s returned status %d\n", what, (int)s_); \
            return 3;                                                             \
        }                                                                         \
    } while (0)

int main(int argc, char **argv)
{
    if (argc < 6) {
        fprintf(stderr, "usage: %s DIR MODEL_ID GUID N_STEPS STEP [--param VR=V] [--set VR=V] "
                        "[--get VR] [--keep-loaded] [--logging-off]\n", argv[0]);
        return 1;
    }
    const char *dir = argv[1], *model = argv[2], *guid = argv[3];
    int n_steps = atoi(argv[4]);
    double h = atof(argv[5]);
    static fmi2ValueReference set_vr[4096], get_vr[4096], par_vr[64];
    static fmi2Real set_value[4096], get_value[4096], par_value[64];
    size_t n_set = 0, n_get = 0, n_par = 0;
    int keep_loaded = 0, logging_on = 1;
    for (int i = 6; i < argc; ++i) {
        if (!strcmp(argv[i], "--set") && i + 1 < argc && n_set < 4096) {
            char *eq = strchr(argv[++i], '=');
            if (!eq) return 1;
            set_vr[n_set] = (fmi2ValueReference)strtoul(argv[i], NULL, 10);
            set_value[n_set++] = atof(eq + 1);
        } else if (!strcmp(argv[i], "--param") && i + 1 < argc && n_par < 64) {
            char *eq = strchr(argv[++i], '=');
            if (!eq) return 1;
            par_vr[n_par] = (fmi2ValueReference)strtoul(argv[i], NULL, 10);
            par_value[n_par++] = atof(eq + 1);
        } else if (!strcmp(argv[i], "--get") && i + 1 < argc && n_get < 4096) {
            get_vr[n_get++] = (fmi2ValueReference)strtoul(argv[++i], NULL, 10);
        } else if (!strcmp(argv[i], "--keep-loaded")) {
            keep_loaded = 1;
        } else if (!strcmp(argv[i], "--logging-off")) {
            logging_on = 0;
        } else {
            fprintf(stderr, "fmu_host: bad argument %s\n", argv[i]);
            return 1;
        }
    }

    char path[4096], resources[4200];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, model);
    snprintf(resources, sizeof resources, "file://%s/resources", dir);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "fmu_host: dlopen %s: %s\n", path, dlerror());
        return 2;
    }
    Instantiate_t instantiate = (Instantiate_t)symbol(lib, "fmi2Instantiate");
    SetupExperiment_t setup = (SetupExperiment_t)symbol(lib, "fmi2SetupExperiment");
    Component_t enter_init = (Component_t)symbol(lib, "fmi2EnterInitializationMode");
    Component_t exit_init = (Component_t)symbol(lib, "fmi2ExitInitializationMode");
    Component_t terminate = (Component_t)symbol(lib, "fmi2Terminate");
    SetReal_t set_real = (SetReal_t)symbol(lib, "fmi2SetReal");
    GetReal_t get_real = (GetReal_t)symbol(lib, "fmi2GetReal");
    DoStep_t do_step = (DoStep_t)symbol(lib, "fmi2DoStep");
    FreeInstance_t free_instance = (FreeInstance_t)symbol(lib, "fmi2FreeInstance");

    fmi2CallbackFunctions callbacks = {log_message, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("c_host", fmi2CoSimulation, guid, resources, &callbacks, 0,
                                logging_on);
    if (!c) {
        fprintf(stderr, "fmu_host: fmi2Instantiate failed\n");
        return 3;
    }
    CHECK(setup(c, 0, 0.0, 0.0, 0, 0.0), "fmi2SetupExperiment");
    CHECK(enter_init(c), "fmi2EnterInitializationMode");
    if (n_par) CHECK(set_real(c, par_vr, n_par, par_value), "fmi2SetReal");
    if (n_set) CHECK(set_real(c, set_vr, n_set, set_value), "fmi2SetReal");
    CHECK(exit_init(c), "fmi2ExitInitializationMode");
    for (int k = 0; k < n_steps; ++k) {  /* drift-free time grid t_k = k h */
        if (n_set) CHECK(set_real(c, set_vr, n_set, set_value), "fmi2SetReal");
        CHECK(do_step(c, k * h, h, 1), "fmi2DoStep");
    }
    if (n_get) CHECK(get_real(c, get_vr, n_get, get_value), "fmi2GetReal");
    for (size_t i = 0; i < n_get; ++i) printf("%u %.17g\n", get_vr[i], get_value[i]);
    fflush(stdout);
    CHECK(terminate(c), "fmi2Terminate");
    free_instance(c);
    if (!keep_loaded && dlclose(lib) != 0) {
        fprintf(stderr, "fmu_host: dlclose: %s\n", dlerror());
        return 4;
    }
    return 0;
}
