/* The Force Dimension device servo of hsc: a native thread that serves the device at its own rate
 * (1 kHz), whatever the Python interpreter around it does.
 *
 * It loads the vendor's SDK library (libdrd, which holds the DHD and DRD functions) with dlopen
 * and calls its C functions directly. Every period it reads the device (pose, velocities, buttons,
 * status), publishes the reading for Python, and sends the held wrench: the last one Python gave,
 * zero when it is older than the wrench timeout or not finite, capped in norm at the device's
 * rated force and torque. Python and this thread share two small records through sequence locks
 * (the thread never waits for Python; Python never waits for a whole period).
 *
 * Frames: everything here is in the device frame D and SI units; hsc's master frame M is Python's
 * business (hsc.devices.forcedimension).
 *
 * Built by hsc.devices.servo at first use with the system C compiler (cc -O2 -shared -fPIC
 * -pthread, linked with -ldl); loaded with ctypes.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define HSC_FD_API_VERSION 1

/* The SDK functions the servo calls: return type, name, parameter types. One line each, in the
 * form a test compares with the argtypes/restype the forcedimension-core bindings declare. */
#define SDK_FUNCTIONS(X)                                                                     \
    X(void, dhdGetSDKVersion, (int *, int *, int *, int *))                                  \
    X(int, dhdGetDeviceCount, (void))                                                        \
    X(int, drdOpen, (void))                                                                  \
    X(int, drdOpenID, (char))                                                                \
    X(int, drdClose, (char))                                                                 \
    X(int, dhdGetSystemType, (char))                                                         \
    X(const char *, dhdGetSystemName, (char))                                                \
    X(bool, dhdHasWrist, (char))                                                             \
    X(bool, dhdHasActiveWrist, (char))                                                       \
    X(bool, drdIsInitialized, (char))                                                        \
    X(int, drdAutoInit, (char))                                                              \
    X(bool, drdIsRunning, (char))                                                            \
    X(int, drdStop, (bool, char))                                                            \
    X(int, dhdSetGravityCompensation, (bool, char))                                          \
    X(int, dhdSetMaxForce, (double, char))                                                   \
    X(int, dhdSetMaxTorque, (double, char))                                                  \
    X(int, dhdSetWatchdog, (unsigned char, char))                                            \
    X(int, dhdEnableForce, (bool, char))                                                     \
    X(int, dhdGetPositionAndOrientationFrame, (double *, double *, double *, double *, char)) \
    X(int, dhdGetPosition, (double *, double *, double *, char))                             \
    X(int, dhdGetLinearVelocity, (double *, double *, double *, char))                       \
    X(int, dhdGetAngularVelocityRad, (double *, double *, double *, char))                   \
    X(unsigned int, dhdGetButtonMask, (char))                                                \
    X(int, dhdGetStatus, (int *, char))                                                      \
    X(int, dhdSetForceAndTorque, (double, double, double, double, double, double, char))     \
    X(int, dhdErrorGetLast, (void))                                                          \
    X(const char *, dhdErrorGetLastStr, (void))

#define SDK_MEMBER(ret, name, args) ret(*name) args;
typedef struct {
    SDK_FUNCTIONS(SDK_MEMBER)
} sdk_t;

/* dhdGetStatus: the status vector (DHD_MAX_STATUS entries) and the indices read here. */
#define STATUS_LEN 17
#define STATUS_FORCE 5
#define STATUS_BRAKE 6
#define STATUS_FORCEOFFCAUSE 14
#define ERROR_TIMEOUT 7 /* DHD_ERROR_TIMEOUT: the velocity estimator has too few positions */

typedef struct {
    double period;         /* [s] servo period */
    double wrench_timeout; /* [s] a held wrench older than this is replaced by zero */
    double max_force;      /* [N] total force cap (norm of f) */
    double max_torque;     /* [N m] total torque cap (norm of tau); 0: no torque */
    int gravity;           /* 1: the SDK compensates the handle's weight */
    int watchdog;          /* firmware watchdog in multiples of 125 us (1..255), 0: none */
    int auto_init;         /* 1: run drdAutoInit on an uncalibrated device (it moves the handle) */
    int realtime;          /* 1: ask for SCHED_FIFO (kept SCHED_OTHER when refused) */
} hsc_fd_config;

typedef struct {
    double stamp;        /* [s] CLOCK_MONOTONIC at the position read */
    double p[3];         /* [m] in D */
    double R[9];         /* R_D_wrist, row-major */
    double v[3];         /* [m/s] in D */
    double w[3];         /* [rad/s] in D */
    double sent[6];      /* the wrench sent in this tick [N, N m] in D */
    unsigned int buttons;
    int forces_on;       /* status FORCE */
    int brake_on;        /* status BRAKE */
    int force_off_cause; /* status FORCEOFFCAUSE (0 none, 1 button, 2 velocity, 3 watchdog, ...) */
    int wrench_fresh;    /* the held wrench was younger than the timeout */
    int capped;          /* the held wrench was scaled down to the caps */
    uint32_t presses[32]; /* rising edges of each button since the servo started */
    uint64_t ticks;      /* servo periods run */
    uint64_t overruns;   /* periods that started more than one period late */
    double max_interval; /* [s] longest time between two sends */
} hsc_fd_sample;

typedef struct {
    void *lib;
    sdk_t sdk;
    int id;
    int has_wrist;
    hsc_fd_config config;
    /* the held wrench (Python writes, the servo reads) */
    volatile uint64_t wrench_seq;
    double wrench[6];
    double wrench_stamp;
    /* the newest sample (the servo writes, Python reads) */
    volatile uint64_t sample_seq;
    hsc_fd_sample sample;
    /* the servo thread */
    pthread_t thread;
    int running;
    volatile int stop;
    volatile int failed;
    volatile int started; /* the thread: 0 starting, 1 serving, -1 forces refused, -2 first read failed */
    int realtime;
    char failure[512];
    double stall_once; /* [s] tests: the servo sleeps this long once (a host that stops) */
} hsc_fd;

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static const char *sdk_error(hsc_fd *h) {
    const char *text = h->sdk.dhdErrorGetLastStr ? h->sdk.dhdErrorGetLastStr() : NULL;
    return text && *text ? text : "no error text";
}

int hsc_fd_api_version(void) { return HSC_FD_API_VERSION; }
int hsc_fd_sample_size(void) { return (int)sizeof(hsc_fd_sample); }
int hsc_fd_config_size(void) { return (int)sizeof(hsc_fd_config); }

/* Load the SDK library and open the device (index < 0: the first). NULL and a message on error. */
hsc_fd *hsc_fd_open(const char *library, int index, char *err, int errlen) {
    void *lib = dlopen(library, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        snprintf(err, errlen, "the Force Dimension SDK library %s could not be loaded (%s)", library, dlerror());
        return NULL;
    }
    hsc_fd *h = calloc(1, sizeof(hsc_fd));
    if (!h) {
        dlclose(lib);
        snprintf(err, errlen, "out of memory");
        return NULL;
    }
    h->lib = lib;
    h->id = -1;
#define SDK_LOAD(ret, name, args)                                                                        \
    *(void **)(&h->sdk.name) = dlsym(lib, #name);                                                        \
    if (!h->sdk.name) {                                                                                  \
        snprintf(err, errlen, "the library %s is not the Force Dimension SDK (it has no %s)", library, #name); \
        dlclose(lib);                                                                                    \
        free(h);                                                                                         \
        return NULL;                                                                                     \
    }
    SDK_FUNCTIONS(SDK_LOAD)
    int major = 0, minor = 0, release = 0, revision = 0;
    h->sdk.dhdGetSDKVersion(&major, &minor, &release, &revision);
    if (major < 3 || (major == 3 && minor < 16)) {
        snprintf(err, errlen, "the Force Dimension SDK %d.%d.%d is too old: 3.16 or later is needed", major, minor,
                 release);
        dlclose(lib);
        free(h);
        return NULL;
    }
    if (h->sdk.dhdGetDeviceCount() < 1) {
        snprintf(err, errlen, "no Force Dimension device found: plug it in, switch it on and check the USB "
                              "permissions (the vendor's udev rules)");
        dlclose(lib);
        free(h);
        return NULL;
    }
    h->id = index < 0 ? h->sdk.drdOpen() : h->sdk.drdOpenID((char)index);
    if (h->id < 0) {
        snprintf(err, errlen, "the Force Dimension device did not open (%s); is another program using it?",
                 sdk_error(h));
        dlclose(lib);
        free(h);
        return NULL;
    }
    h->has_wrist = h->sdk.dhdHasWrist((char)h->id) ? 1 : 0;
    return h;
}

int hsc_fd_device_type(hsc_fd *h) { return h->sdk.dhdGetSystemType((char)h->id); }
int hsc_fd_has_wrist(hsc_fd *h) { return h->has_wrist; }
int hsc_fd_has_active_wrist(hsc_fd *h) { return h->sdk.dhdHasActiveWrist((char)h->id) ? 1 : 0; }
int hsc_fd_realtime(hsc_fd *h) { return h->realtime; }
const char *hsc_fd_failure(hsc_fd *h) { return h->failure; }
void hsc_fd_stall_once(hsc_fd *h, double seconds) { h->stall_once = seconds; }

void hsc_fd_device_name(hsc_fd *h, char *out, int len) {
    const char *name = h->sdk.dhdGetSystemName((char)h->id);
    snprintf(out, len, "%s", name ? name : "");
}

/* ------------------------------------------------------------------ shared records */
void hsc_fd_set_wrench(hsc_fd *h, const double *wrench, double stamp) {
    uint64_t seq = h->wrench_seq;
    __atomic_store_n(&h->wrench_seq, seq + 1, __ATOMIC_RELEASE); /* odd: being written */
    __atomic_thread_fence(__ATOMIC_SEQ_CST);
    memcpy(h->wrench, wrench, sizeof h->wrench);
    h->wrench_stamp = stamp;
    __atomic_store_n(&h->wrench_seq, seq + 2, __ATOMIC_RELEASE);
}

/* The servo's copy of the held wrench; 0 when Python is in the middle of writing it. */
static int held_wrench(hsc_fd *h, double *wrench, double *stamp) {
    uint64_t before = __atomic_load_n(&h->wrench_seq, __ATOMIC_ACQUIRE);
    if (before & 1) return 0;
    memcpy(wrench, h->wrench, 6 * sizeof(double));
    *stamp = h->wrench_stamp;
    __atomic_thread_fence(__ATOMIC_ACQUIRE);
    return __atomic_load_n(&h->wrench_seq, __ATOMIC_ACQUIRE) == before;
}

static void publish(hsc_fd *h, const hsc_fd_sample *s) {
    uint64_t seq = h->sample_seq;
    __atomic_store_n(&h->sample_seq, seq + 1, __ATOMIC_RELEASE);
    __atomic_thread_fence(__ATOMIC_SEQ_CST);
    h->sample = *s;
    __atomic_store_n(&h->sample_seq, seq + 2, __ATOMIC_RELEASE);
}

/* The newest sample: 0, or -1 once the servo failed (hsc_fd_failure says why). */
int hsc_fd_read(hsc_fd *h, hsc_fd_sample *out) {
    for (int attempt = 0;; attempt++) {
        uint64_t before = __atomic_load_n(&h->sample_seq, __ATOMIC_ACQUIRE);
        if (!(before & 1)) {
            *out = h->sample;
            __atomic_thread_fence(__ATOMIC_ACQUIRE);
            if (__atomic_load_n(&h->sample_seq, __ATOMIC_ACQUIRE) == before) break;
        }
        if (attempt > 64) sched_yield();
    }
    return __atomic_load_n(&h->failed, __ATOMIC_ACQUIRE) ? -1 : 0;
}

/* ------------------------------------------------------------------ one tick */
static void cap_norm(double *v, double cap, int *capped) {
    double n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (cap <= 0.0) {
        if (n > 0.0) *capped = 1;
        v[0] = v[1] = v[2] = 0.0;
    } else if (n > cap) {
        double s = cap / n;
        v[0] *= s, v[1] *= s, v[2] *= s;
        *capped = 1;
    }
}

/* The wrench to send now [N, N m] in D: the held one if fresh and finite, capped in norm. */
static void command(hsc_fd *h, double t, double *out, int *fresh, int *capped, double *last, double *last_stamp) {
    double wrench[6], stamp;
    if (held_wrench(h, wrench, &stamp)) {
        memcpy(last, wrench, sizeof wrench);
        *last_stamp = stamp;
    }
    *fresh = t - *last_stamp <= h->config.wrench_timeout;
    int finite = 1;
    for (int i = 0; i < 6; i++) finite &= isfinite(last[i]) ? 1 : 0;
    *capped = 0;
    if (!*fresh || !finite) {
        memset(out, 0, 6 * sizeof(double));
        return;
    }
    memcpy(out, last, 6 * sizeof(double));
    cap_norm(out, h->config.max_force, capped);
    cap_norm(out + 3, h->config.max_torque, capped);
}

static int fail(hsc_fd *h, const char *what) {
    snprintf(h->failure, sizeof h->failure, "%s failed (%s)", what, sdk_error(h));
    return -1;
}

static int velocity(hsc_fd *h, int (*get)(double *, double *, double *, char), double *out, const char *what) {
    if (get(&out[0], &out[1], &out[2], (char)h->id) < 0) {
        if (h->sdk.dhdErrorGetLast() != ERROR_TIMEOUT) return fail(h, what);
        out[0] = out[1] = out[2] = 0.0;
    }
    return 0;
}

/* Read, publish, send. -1 (and h->failure) when the device stopped answering. */
static int tick(hsc_fd *h, hsc_fd_sample *s, double *last, double *last_stamp) {
    char id = (char)h->id;
    double R[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    int status[STATUS_LEN] = {0};
    int r = h->has_wrist ? h->sdk.dhdGetPositionAndOrientationFrame(&s->p[0], &s->p[1], &s->p[2], R, id)
                         : h->sdk.dhdGetPosition(&s->p[0], &s->p[1], &s->p[2], id);
    if (r < 0) return fail(h, "reading the position");
    s->stamp = now_s();
    memcpy(s->R, R, sizeof R);
    if (velocity(h, h->sdk.dhdGetLinearVelocity, s->v, "reading the linear velocity") < 0) return -1;
    if (h->has_wrist) {
        if (velocity(h, h->sdk.dhdGetAngularVelocityRad, s->w, "reading the angular velocity") < 0) return -1;
    } else {
        s->w[0] = s->w[1] = s->w[2] = 0.0;
    }
    unsigned int before = s->buttons;
    s->buttons = h->sdk.dhdGetButtonMask(id);
    for (int b = 0; b < 32; b++)
        if ((s->buttons >> b & 1u) && !(before >> b & 1u)) s->presses[b]++; /* a press between two Python reads counts */
    if (h->sdk.dhdGetStatus(status, id) < 0) return fail(h, "reading the status");
    s->forces_on = status[STATUS_FORCE] != 0;
    s->brake_on = status[STATUS_BRAKE] != 0;
    s->force_off_cause = status[STATUS_FORCEOFFCAUSE];
    for (int i = 0; i < 12; i++) {
        double x = i < 3 ? s->p[i] : i < 6 ? s->v[i - 3] : i < 9 ? s->w[i - 6] : 0.0;
        if (!isfinite(x)) {
            snprintf(h->failure, sizeof h->failure, "a finite reading failed (the device sent NaN or inf)");
            return -1;
        }
    }
    command(h, s->stamp, s->sent, &s->wrench_fresh, &s->capped, last, last_stamp);
    if (h->sdk.dhdSetForceAndTorque(s->sent[0], s->sent[1], s->sent[2], s->sent[3], s->sent[4], s->sent[5], id) < 0)
        return fail(h, "sending the force");
    return 0;
}

static void timespec_add(struct timespec *t, double seconds) {
    long long ns = (long long)t->tv_nsec + (long long)llround(seconds * 1e9);
    t->tv_sec += (time_t)(ns / 1000000000LL);
    t->tv_nsec = (long)(ns % 1000000000LL);
}

static int timespec_before(const struct timespec *a, const struct timespec *b) {
    return a->tv_sec < b->tv_sec || (a->tv_sec == b->tv_sec && a->tv_nsec < b->tv_nsec);
}

/* The servo thread. It enables the forces and takes the first reading itself, so that every force
 * command from then on comes from this thread at its own priority (a creating thread descheduled
 * between its last command and this thread's first would leave a gap, and could let the firmware
 * watchdog trip); at a stop it sends zero force and disables the forces itself, one period after
 * its last command. */
static void *servo(void *arg) {
    hsc_fd *h = arg;
    char id = (char)h->id;
    hsc_fd_sample s;
    memset(&s, 0, sizeof s);
    double last[6] = {0}, last_stamp = -INFINITY;
    if (h->sdk.dhdSetForceAndTorque(0, 0, 0, 0, 0, 0, id) < 0 || h->sdk.dhdEnableForce(true, id) < 0) {
        snprintf(h->failure, sizeof h->failure, "%s", sdk_error(h));
        __atomic_store_n(&h->started, -1, __ATOMIC_RELEASE);
        return NULL;
    }
    if (tick(h, &s, last, &last_stamp) < 0) {
        __atomic_store_n(&h->started, -2, __ATOMIC_RELEASE);
        return NULL;
    }
    double previous_send = now_s();
    s.ticks = 1;
    publish(h, &s);
    __atomic_store_n(&h->started, 1, __ATOMIC_RELEASE);
    struct timespec deadline, now;
    clock_gettime(CLOCK_MONOTONIC, &deadline);
    for (;;) {
        timespec_add(&deadline, h->config.period);
        clock_gettime(CLOCK_MONOTONIC, &now);
        struct timespec late = deadline;
        timespec_add(&late, h->config.period);
        if (timespec_before(&late, &now)) { /* more than a period late: no catch-up burst */
            s.overruns++;
            deadline = now;
        } else {
            while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &deadline, NULL) == EINTR) {
            }
        }
        if (__atomic_load_n(&h->stop, __ATOMIC_ACQUIRE)) {
            h->sdk.dhdSetForceAndTorque(0, 0, 0, 0, 0, 0, id);
            h->sdk.dhdEnableForce(false, id);
            return NULL;
        }
        if (tick(h, &s, last, &last_stamp) < 0) {
            __atomic_store_n(&h->failed, 1, __ATOMIC_RELEASE);
            h->sdk.dhdSetForceAndTorque(0, 0, 0, 0, 0, 0, id); /* the device may be gone */
            publish(h, &s);
            return NULL;
        }
        double t = now_s();
        if (t - previous_send > s.max_interval) s.max_interval = t - previous_send;
        previous_send = t;
        s.ticks++;
        publish(h, &s);
        if (h->stall_once > 0.0) { /* tests only: a host that stops sending */
            struct timespec pause = {0, 0};
            timespec_add(&pause, h->stall_once);
            h->stall_once = 0.0;
            nanosleep(&pause, NULL);
        }
    }
}

/* Configure the device (calibration, gravity, the SDK's caps, the watchdog, forces on), take the
 * first sample and start the servo. -1 and a message on error (the device stays open). */
int hsc_fd_start(hsc_fd *h, const hsc_fd_config *config, char *err, int errlen) {
    char id = (char)h->id;
    char name[128];
    hsc_fd_device_name(h, name, sizeof name);
    const char *dev = *name ? name : "device";
    h->config = *config;
    if (!h->sdk.drdIsInitialized(id)) {
        if (!config->auto_init) {
            snprintf(err, errlen, "the Force Dimension %s is not calibrated: run the vendor's autoinit (or give "
                                  "auto_init=true to let hsc run drdAutoInit, which moves the handle: hands off) "
                                  "and start again", dev);
            return -1;
        }
        if (h->sdk.drdAutoInit(id) < 0 || !h->sdk.drdIsInitialized(id)) {
            snprintf(err, errlen, "the automatic calibration of the %s failed (%s)", dev, sdk_error(h));
            return -1;
        }
        if (h->sdk.drdIsRunning(id) && h->sdk.drdStop(true, id) < 0) {
            snprintf(err, errlen, "the %s's robotic regulation did not stop after its calibration (%s)", dev,
                     sdk_error(h));
            return -1;
        }
    }
    if (h->sdk.dhdSetGravityCompensation(config->gravity ? true : false, id) < 0) {
        snprintf(err, errlen, "gravity compensation could not be set on the %s (%s)", dev, sdk_error(h));
        return -1;
    }
    if (h->sdk.dhdSetMaxForce(config->max_force, id) < 0 ||
        (config->max_torque > 0.0 && h->sdk.dhdSetMaxTorque(config->max_torque, id) < 0)) {
        snprintf(err, errlen, "the %s refused its force limits (%s)", dev, sdk_error(h));
        return -1;
    }
    if (config->watchdog > 0 && h->sdk.dhdSetWatchdog((unsigned char)config->watchdog, id) < 0) {
        snprintf(err, errlen, "the %s did not accept a firmware watchdog (%s); give watchdog=0 to run without one "
                              "(a host that stops then leaves its last force on)", dev, sdk_error(h));
        return -1;
    }
    h->stop = 0;
    h->started = 0;
    pthread_attr_t attr;
    pthread_attr_init(&attr);
    h->realtime = 0;
    if (config->realtime) {
        struct sched_param param = {.sched_priority = 80};
        pthread_attr_setinheritsched(&attr, PTHREAD_EXPLICIT_SCHED);
        pthread_attr_setschedpolicy(&attr, SCHED_FIFO);
        pthread_attr_setschedparam(&attr, &param);
        if (pthread_create(&h->thread, &attr, servo, h) == 0) h->realtime = h->running = 1;
        pthread_attr_destroy(&attr);
        pthread_attr_init(&attr);
    }
    if (!h->running) {
        if (pthread_create(&h->thread, &attr, servo, h) != 0) {
            pthread_attr_destroy(&attr);
            snprintf(err, errlen, "the servo thread could not be started");
            return -1;
        }
        h->running = 1;
    }
    pthread_attr_destroy(&attr);
    int started;
    for (int waited = 0; (started = __atomic_load_n(&h->started, __ATOMIC_ACQUIRE)) == 0; waited++) {
        struct timespec pause = {0, 200000};
        nanosleep(&pause, NULL);
        if (waited > 25000) { /* 5 s */
            h->stop = 1;
            pthread_join(h->thread, NULL);
            h->running = 0;
            snprintf(err, errlen, "the servo thread of the %s did not start", dev);
            return -1;
        }
    }
    if (started < 0) {
        pthread_join(h->thread, NULL);
        h->running = 0;
        if (started == -1)
            snprintf(err, errlen, "forces could not be enabled on the %s (%s)", dev, h->failure);
        else
            snprintf(err, errlen, "the %s opened but could not be read (%s)", dev, h->failure);
        h->failure[0] = 0;
        return -1;
    }
    return 0;
}

/* Stop the servo (it sends zero force and disables forces), close the device and free the handle. */
void hsc_fd_close(hsc_fd *h) {
    if (!h) return;
    char id = (char)h->id;
    __atomic_store_n(&h->stop, 1, __ATOMIC_RELEASE);
    int served = h->running && !__atomic_load_n(&h->failed, __ATOMIC_ACQUIRE);
    if (h->running) pthread_join(h->thread, NULL); /* a serving thread sends zero and disables forces */
    h->running = 0;
    if (!served) { /* no thread, or it stopped on a failure: best effort from here */
        h->sdk.dhdSetForceAndTorque(0, 0, 0, 0, 0, 0, id);
        h->sdk.dhdEnableForce(false, id);
    }
    h->sdk.drdClose(id);
    dlclose(h->lib);
    free(h);
}
