/* STAND-IN for the Force Dimension SDK library libdrd (not the vendor's library, no device behind it).
 *
 * It exports the SDK's C functions that hsc's device servo calls, with the SDK's names and
 * parameter types, behind a scripted omega.6 at rest (tests set its state with the standin_*
 * functions below). It also models what a test must see of the device's own safety:
 *
 * - every force command is logged with the time it arrived (CLOCK_MONOTONIC), so the servo's
 *   timing is measured from outside the servo; with HSC_STANDIN_FD_LOG set, the log is written to
 *   that file at exit (records of 7 doubles: t, fx, fy, fz, tx, ty, tz; the first 2^18 commands);
 * - the firmware watchdog: a force command arriving later than the watchdog duration after the
 *   previous one finds the forces disabled (status FORCE 0, force-off cause WATCHDOG), as the
 *   device's firmware would have done in the gap; enableForce turns them on again;
 * - dhdSetMaxForce / dhdSetMaxTorque clamp the force it "renders" (kept beside the sent one);
 * - the calibration state (drdIsInitialized, drdAutoInit) and the brake.
 *
 * tests/standin_libdrd.py builds it, adds a stub for every other symbol the forcedimension-core
 * bindings bind (so the real bindings load it too), and drives it through ctypes.
 */
#define _GNU_SOURCE
#include <math.h>
#include <pthread.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define LOG_MAX (1 << 18) /* 262 s at 1 kHz */
#define ERROR_COM 1
#define ERROR_TIMEOUT 7

static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static int device_type = 34; /* OMEGA6_RIGHT */
static char device_name[64] = "omega.6";
static int has_wrist = 1, has_active_wrist = 0, device_count = 1, open_result = 0;
static int calibrated = 1, auto_init_result = 0, auto_inits = 0, running = 0;
/* an omega.6 at rest reports its wrist turned pi/4 about y (its SDK's internal frame) */
#define REST_FRAME {0.70710678118654752, 0, 0.70710678118654752, 0, 1, 0, -0.70710678118654752, 0, 0.70710678118654752}
static double position[3], frame[9] = REST_FRAME, lin_vel[3], ang_vel[3];
static unsigned int buttons;
static int fail_reads, fail_position, fail_velocity, velocity_timeout, fail_watchdog;
static int forces_on, brake_on, force_off_cause, gravity = -1, watchdog_value, watchdog_trips;
static double max_force = -1.0, max_torque = -1.0;
static int last_error;
static int enable_calls, gravity_calls, open_calls, close_calls, status_calls;
static double *force_log;
static long force_count;
static double last_force_time = -1.0;
static double rendered[6];

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int failed(int code) {
    last_error = code;
    return -1;
}

/* ---------------------------------------------------------------- the SDK's functions */
void dhdGetSDKVersion(int *major, int *minor, int *release, int *revision) {
    *major = 3, *minor = 17, *release = 1, *revision = 0;
}
int dhdGetDeviceCount(void) { return device_count; }
int drdOpen(void) { open_calls++; return open_result < 0 ? failed(ERROR_COM) : open_result; }
int drdOpenID(char index) { open_calls++; return open_result < 0 || index >= device_count ? failed(ERROR_COM) : index; }
int dhdOpen(void) { return drdOpen(); }
int dhdOpenID(char index) { return drdOpenID(index); }
int drdClose(char id) { (void)id; close_calls++; forces_on = 0; return 0; }
int dhdClose(char id) { return drdClose(id); }
int dhdGetSystemType(char id) { (void)id; return device_type; }
const char *dhdGetSystemName(char id) { (void)id; return device_name; }
bool dhdHasWrist(char id) { (void)id; return has_wrist; }
bool dhdHasActiveWrist(char id) { (void)id; return has_active_wrist; }
bool drdIsInitialized(char id) { (void)id; return calibrated; }
int drdAutoInit(char id) {
    (void)id;
    auto_inits++;
    if (auto_init_result < 0) return failed(ERROR_COM);
    calibrated = 1, running = 1;
    return 0;
}
bool drdIsRunning(char id) { (void)id; return running; }
int drdStop(bool frc, char id) { (void)id; running = 0; if (!frc) forces_on = 0; return 0; }
int dhdSetGravityCompensation(bool on, char id) { (void)id; gravity_calls++; gravity = on; return 0; }
int dhdSetMaxForce(double f, char id) { (void)id; max_force = f; return 0; }
int dhdSetMaxTorque(double t, char id) { (void)id; max_torque = t; return 0; }
int dhdSetWatchdog(unsigned char value, char id) {
    (void)id;
    if (fail_watchdog) return failed(ERROR_COM);
    watchdog_value = value;
    return 0;
}
int dhdGetWatchdog(unsigned char *value, char id) { (void)id; *value = (unsigned char)watchdog_value; return 0; }
int dhdEnableForce(bool on, char id) {
    (void)id;
    enable_calls++;
    forces_on = on;
    if (on) force_off_cause = 0;
    return 0;
}
int dhdGetPosition(double *px, double *py, double *pz, char id) {
    (void)id;
    *px = position[0], *py = position[1], *pz = position[2];
    return fail_reads || fail_position ? failed(ERROR_COM) : 0;
}
int dhdGetPositionAndOrientationFrame(double *px, double *py, double *pz, double *matrix, char id) {
    memcpy(matrix, frame, sizeof frame);
    return dhdGetPosition(px, py, pz, id);
}
static int velocity(const double *v, double *x, double *y, double *z) {
    if (fail_reads || fail_velocity) return failed(ERROR_COM);
    if (velocity_timeout) return failed(ERROR_TIMEOUT);
    *x = v[0], *y = v[1], *z = v[2];
    return 0;
}
int dhdGetLinearVelocity(double *x, double *y, double *z, char id) { (void)id; return velocity(lin_vel, x, y, z); }
int dhdGetAngularVelocityRad(double *x, double *y, double *z, char id) { (void)id; return velocity(ang_vel, x, y, z); }
unsigned int dhdGetButtonMask(char id) { (void)id; return buttons; }
int dhdGetStatus(int *status, char id) {
    (void)id;
    status_calls++;
    memset(status, 0, 17 * sizeof(int));
    status[0] = status[1] = 1; /* power, connected */
    status[5] = forces_on;
    status[6] = brake_on;
    status[10] = gravity > 0;
    status[14] = force_off_cause;
    return fail_reads ? failed(ERROR_COM) : 0;
}
static void clamp_norm(double *v, double cap) {
    double n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (cap >= 0.0 && n > cap && n > 0.0) v[0] *= cap / n, v[1] *= cap / n, v[2] *= cap / n;
}
int dhdSetForceAndTorque(double fx, double fy, double fz, double tx, double ty, double tz, char id) {
    (void)id;
    double t = now_s();
    pthread_mutex_lock(&lock);
    if (watchdog_value > 0 && last_force_time >= 0.0 && t - last_force_time > watchdog_value * 125e-6 && forces_on) {
        watchdog_trips++; /* the firmware zeroed the force during the gap */
        forces_on = 0;
        force_off_cause = 3;
    }
    last_force_time = t;
    if (force_log && force_count < LOG_MAX) {
        double *r = force_log + 7 * force_count;
        r[0] = t, r[1] = fx, r[2] = fy, r[3] = fz, r[4] = tx, r[5] = ty, r[6] = tz;
        force_count++;
    }
    double f[6] = {fx, fy, fz, tx, ty, tz};
    clamp_norm(f, max_force);
    clamp_norm(f + 3, max_torque);
    if (!forces_on || brake_on) memset(f, 0, sizeof f);
    memcpy(rendered, f, sizeof f);
    pthread_mutex_unlock(&lock);
    return fail_reads ? failed(ERROR_COM) : 0;
}
int dhdErrorGetLast(void) { return last_error; }
const char *dhdErrorGetLastStr(void) {
    return last_error == ERROR_COM ? "communication error" : last_error == ERROR_TIMEOUT ? "timeout" : "no error";
}
const char *dhdErrorGetStr(int error) { return error == ERROR_COM ? "communication error" : "no error"; }

/* ---------------------------------------------------------------- the test's handles */
void standin_reset(void) {
    pthread_mutex_lock(&lock);
    device_type = 34, has_wrist = 1, has_active_wrist = 0, device_count = 1, open_result = 0;
    snprintf(device_name, sizeof device_name, "omega.6");
    calibrated = 1, auto_init_result = 0, auto_inits = 0, running = 0;
    memset(position, 0, sizeof position), memset(lin_vel, 0, sizeof lin_vel), memset(ang_vel, 0, sizeof ang_vel);
    double rest[9] = REST_FRAME;
    memcpy(frame, rest, sizeof frame);
    buttons = 0, fail_reads = fail_position = fail_velocity = velocity_timeout = fail_watchdog = 0;
    forces_on = brake_on = force_off_cause = 0, gravity = -1, watchdog_value = watchdog_trips = 0;
    max_force = max_torque = -1.0, last_error = 0;
    enable_calls = gravity_calls = open_calls = close_calls = status_calls = 0;
    force_count = 0, last_force_time = -1.0;
    memset(rendered, 0, sizeof rendered);
    pthread_mutex_unlock(&lock);
}
void standin_set_device(int type, const char *name, int wrist, int active_wrist, int count, int open) {
    device_type = type, has_wrist = wrist, has_active_wrist = active_wrist, device_count = count, open_result = open;
    snprintf(device_name, sizeof device_name, "%s", name);
}
void standin_set_pose(const double *p, const double *R) { memcpy(position, p, sizeof position); memcpy(frame, R, sizeof frame); }
void standin_set_velocity(const double *v, const double *w) { memcpy(lin_vel, v, sizeof lin_vel); memcpy(ang_vel, w, sizeof ang_vel); }
void standin_set_buttons(unsigned int mask) { buttons = mask; }
void standin_set_failures(int reads, int pos, int vel, int timeout, int watchdog) {
    fail_reads = reads, fail_position = pos, fail_velocity = vel, velocity_timeout = timeout, fail_watchdog = watchdog;
}
void standin_set_calibration(int is_calibrated, int auto_init_fails) { calibrated = is_calibrated, auto_init_result = auto_init_fails ? -1 : 0; }
void standin_set_brake(int on, int cause) {
    brake_on = on;
    if (on) forces_on = 0, force_off_cause = cause;
}
void standin_force_off(int cause) { forces_on = 0, force_off_cause = cause; }
long standin_force_count(void) { return force_count; }
int standin_force(long i, double *record) {
    pthread_mutex_lock(&lock);
    int ok = i >= 0 && i < force_count;
    if (ok) memcpy(record, force_log + 7 * i, 7 * sizeof(double));
    pthread_mutex_unlock(&lock);
    return ok ? 0 : -1;
}
void standin_rendered(double *out) { pthread_mutex_lock(&lock); memcpy(out, rendered, sizeof rendered); pthread_mutex_unlock(&lock); }
/* what the servo set: gravity, max force, max torque, watchdog, trips, forces on, auto inits, enable calls */
void standin_settings(double *out) {
    out[0] = gravity, out[1] = max_force, out[2] = max_torque, out[3] = watchdog_value, out[4] = watchdog_trips;
    out[5] = forces_on, out[6] = auto_inits, out[7] = enable_calls, out[8] = open_calls, out[9] = close_calls;
    out[10] = status_calls, out[11] = calibrated;
}

/* The log is allocated and touched when the library loads: a page fault in the servo's thread
 * (which waits for the process's memory map, held by whatever the interpreter is mapping) would be
 * the stand-in's delay, not the servo's. */
__attribute__((constructor)) static void allocate_log(void) {
    force_log = malloc(sizeof(double) * 7 * LOG_MAX);
    if (force_log) memset(force_log, 0, sizeof(double) * 7 * LOG_MAX);
}

__attribute__((destructor)) static void write_log(void) {
    const char *path = getenv("HSC_STANDIN_FD_LOG");
    if (!path || !*path || !force_log) return;
    FILE *f = fopen(path, "wb");
    if (!f) return;
    fwrite(force_log, sizeof(double) * 7, (size_t)force_count, f);
    fclose(f);
}
