/* The HIL's probe: per-CPU steal, CPU pressure and the scheduler's counters of every
 * thread of the given processes (and of their children), sampled on a fine grid, so
 * that each missed period of a HIL run can be put beside what the machine, the other
 * processes and the node itself did in its window.
 *
 *   hil_probe PERIOD_NS SECONDS PRIORITY OUT_FILE PID [PID ...] [-PID ...]
 *
 * Every PERIOD_NS (absolute CLOCK_MONOTONIC grid) it reads
 *   /proc/stat            the 8th field (steal, USER_HZ ticks) of every cpuN line;
 *   /proc/pressure/cpu    some/full total (us; absent: -1);
 *   /proc/P/task/T/schedstat  on-CPU ns, run delay ns (runnable, waiting for a CPU), slices;
 *   /proc/P/task/T/status     voluntary / nonvoluntary context switches;
 * for every thread T of each PID and of the PID's children (re-listed every 250 ms), but
 * not of a -PID (the bench's floor and sampler processes); status only when schedstat
 * moved (a thread that did not run did not switch).
 * OUT_FILE: int64 records of W = max(8, 5 + ncpu) cells. The first is a header
 * [-1, ncpu, W, PERIOD_NS, USER_HZ, 0...]; then per sample one global record
 * [0, t_before, t_after, psi_some_us, psi_full_us, steal_cpu0, steal_cpu1, ...] and one
 * record [tid, t_after, cpu_ns, run_delay_ns, slices, nvcsw, nivcsw, 0...] per thread
 * whose counters changed since its last record (times: CLOCK_MONOTONIC ns, the clock
 * Python's time.monotonic() reads). PRIORITY > 0: SCHED_FIFO at it (default of the bench: 1,
 * below the HIL's real-time threads and above every normal process: it never delays the
 * former and the latter do not delay it). SIGTERM ends the run. Its own CPU time (us) goes
 * to stderr as "cpu_us N samples M". Bench code, not ECU code (stdio, heap).
 */
#define _GNU_SOURCE
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <sched.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <time.h>
#include <unistd.h>

#define MAX_CPUS 64
#define MAX_TASKS 64
#define MAX_PIDS 16

static volatile sig_atomic_t stop_now;

static void on_term(int sig)
{
    (void)sig;
    stop_now = 1;
}

static int64_t now_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (int64_t)t.tv_sec * 1000000000LL + t.tv_nsec;
}

struct task {
    int tid;
    int fd_sched, fd_status;
    int64_t last[5];
    int seen; /* listed in the latest scan */
};

static struct task tasks[MAX_TASKS];
static int ntasks;
static int excluded[MAX_PIDS], nexcluded;
static char buf[1 << 16];

static ssize_t slurp(int fd)
{
    ssize_t n = pread(fd, buf, sizeof buf - 1, 0);
    if (n >= 0)
        buf[n] = '\0';
    return n;
}

static void add_task(int pid, int tid)
{
    for (int i = 0; i < ntasks; i++)
        if (tasks[i].tid == tid) {
            tasks[i].seen = 1;
            return;
        }
    if (ntasks == MAX_TASKS)
        return;
    char path[128];
    snprintf(path, sizeof path, "/proc/%d/task/%d/schedstat", pid, tid);
    int a = open(path, O_RDONLY);
    snprintf(path, sizeof path, "/proc/%d/task/%d/status", pid, tid);
    int b = open(path, O_RDONLY);
    if (a < 0 || b < 0) {
        if (a >= 0)
            close(a);
        if (b >= 0)
            close(b);
        return;
    }
    struct task *t = &tasks[ntasks++];
    memset(t, 0, sizeof *t);
    t->tid = tid;
    t->fd_sched = a;
    t->fd_status = b;
    t->last[0] = -1;
    t->seen = 1;
}

static void scan_pid(int pid, int depth)
{
    char path[128];
    if (pid == getpid())
        return;
    for (int i = 0; i < nexcluded; i++)
        if (excluded[i] == pid)
            return;
    snprintf(path, sizeof path, "/proc/%d/task", pid);
    DIR *d = opendir(path);
    if (d == NULL)
        return;
    struct dirent *e;
    int tids[MAX_TASKS], n = 0;
    while ((e = readdir(d)) != NULL && n < MAX_TASKS)
        if (e->d_name[0] >= '0' && e->d_name[0] <= '9')
            tids[n++] = atoi(e->d_name);
    closedir(d);
    for (int i = 0; i < n; i++) {
        add_task(pid, tids[i]);
        if (depth > 0) {
            snprintf(path, sizeof path, "/proc/%d/task/%d/children", pid, tids[i]);
            FILE *f = fopen(path, "r");
            if (f == NULL)
                continue;
            int child;
            while (fscanf(f, "%d", &child) == 1)
                scan_pid(child, depth - 1);
            fclose(f);
        }
    }
}

static void drop_task(int i)
{
    close(tasks[i].fd_sched);
    close(tasks[i].fd_status);
    tasks[i] = tasks[--ntasks];
}

static int64_t field_after(const char *key)
{
    const char *p = strstr(buf, key);
    return p ? strtoll(p + strlen(key), NULL, 10) : -1;
}

int main(int argc, char **argv)
{
    if (argc < 6) {
        fprintf(stderr, "usage: %s PERIOD_NS SECONDS PRIORITY OUT_FILE PID [PID ...]\n", argv[0]);
        return 2;
    }
    int64_t period = strtoll(argv[1], NULL, 10);
    double seconds = strtod(argv[2], NULL);
    int prio = atoi(argv[3]);
    int pids[MAX_PIDS], npids = 0;
    for (int i = 5; i < argc; i++) {
        int p = atoi(argv[i]);
        if (p < 0 && nexcluded < MAX_PIDS)
            excluded[nexcluded++] = -p;
        else if (p > 0 && npids < MAX_PIDS)
            pids[npids++] = p;
    }
    if (period <= 0 || seconds <= 0) {
        fprintf(stderr, "hil_probe: PERIOD_NS and SECONDS must be > 0\n");
        return 2;
    }
    int fd_stat = open("/proc/stat", O_RDONLY);
    int fd_psi = open("/proc/pressure/cpu", O_RDONLY);
    if (fd_stat < 0) {
        fprintf(stderr, "hil_probe: /proc/stat: %s\n", strerror(errno));
        return 3;
    }
    slurp(fd_stat);
    int ncpu = 0;
    for (char *p = buf; (p = strstr(p, "\ncpu")) != NULL; p++)
        ncpu++;
    if (ncpu > MAX_CPUS)
        ncpu = MAX_CPUS;
    int width = 5 + ncpu > 8 ? 5 + ncpu : 8;
    FILE *out = fopen(argv[4], "wb");
    if (out == NULL) {
        fprintf(stderr, "hil_probe: cannot write %s\n", argv[4]);
        return 3;
    }
    static char obuf[1 << 16]; /* small writes: the kernel copies each without a break (preempt=none) */
    setvbuf(out, obuf, _IOFBF, sizeof obuf);
    if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0)
        fprintf(stderr, "hil_probe: warning: mlockall: %s\n", strerror(errno));
    if (prio > 0) {
        struct sched_param sp;
        memset(&sp, 0, sizeof sp);
        sp.sched_priority = prio;
        if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0)
            fprintf(stderr, "hil_probe: warning: SCHED_FIFO %d: %s\n", prio, strerror(errno));
    }
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_term;
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    int64_t rec[5 + MAX_CPUS > 8 ? 5 + MAX_CPUS : 8];
    memset(rec, 0, sizeof rec);
    rec[0] = -1;
    rec[1] = ncpu;
    rec[2] = width;
    rec[3] = period;
    rec[4] = sysconf(_SC_CLK_TCK);
    fwrite(rec, sizeof *rec, (size_t)width, out);
    int64_t due = now_ns() + period, end = due + (int64_t)(seconds * 1e9), next_scan = 0;
    long samples = 0;
    while (!stop_now && due < end) {
        struct timespec t = {(time_t)(due / 1000000000LL), (long)(due % 1000000000LL)};
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &t, NULL) == EINTR && !stop_now) {
        }
        if (stop_now)
            break;
        due += period;
        int64_t t0 = now_ns();
        if (t0 >= next_scan) {
            for (int i = 0; i < ntasks; i++)
                tasks[i].seen = 0;
            for (int i = 0; i < npids; i++)
                scan_pid(pids[i], 2);
            for (int i = ntasks - 1; i >= 0; i--)
                if (!tasks[i].seen)
                    drop_task(i);
            next_scan = t0 + 250000000LL;
        }
        memset(rec, 0, sizeof rec);
        rec[1] = t0;
        rec[3] = rec[4] = -1;
        if (slurp(fd_stat) > 0) {
            int c = 0;
            for (char *p = buf; (p = strstr(p, "\ncpu")) != NULL && c < ncpu; c++) {
                p += 4;
                char *q = p;
                strtol(q, &q, 10); /* the cpu number */
                long long v = 0;
                for (int k = 0; k < 8; k++)
                    v = strtoll(q, &q, 10);
                rec[5 + c] = v;
            }
        }
        if (fd_psi >= 0 && slurp(fd_psi) > 0) {
            char *full = strstr(buf, "full");
            rec[3] = field_after("total=");
            if (full != NULL) {
                char *p = strstr(full, "total=");
                rec[4] = p ? strtoll(p + 6, NULL, 10) : -1;
            }
        }
        int64_t t1 = now_ns();
        rec[2] = t1;
        fwrite(rec, sizeof *rec, (size_t)width, out);
        for (int i = ntasks - 1; i >= 0; i--) {
            struct task *k = &tasks[i];
            int64_t v[5];
            if (slurp(k->fd_sched) <= 0) {
                drop_task(i);
                continue;
            }
            long long a = 0, b = 0, s = 0;
            if (sscanf(buf, "%lld %lld %lld", &a, &b, &s) != 3)
                continue;
            v[0] = a;
            v[1] = b;
            v[2] = s;
            if (k->last[0] == a && k->last[1] == b && k->last[2] == s)
                continue;
            if (slurp(k->fd_status) <= 0) {
                drop_task(i);
                continue;
            }
            v[3] = field_after("\nvoluntary_ctxt_switches:");
            v[4] = field_after("nonvoluntary_ctxt_switches:");
            if (memcmp(v, k->last, sizeof v) == 0)
                continue;
            memcpy(k->last, v, sizeof v);
            memset(rec, 0, sizeof rec);
            rec[0] = k->tid;
            rec[1] = t1;
            memcpy(&rec[2], v, sizeof v);
            fwrite(rec, sizeof *rec, (size_t)width, out);
        }
        samples++;
    }
    fclose(out);
    struct rusage ru;
    if (getrusage(RUSAGE_SELF, &ru) == 0)
        fprintf(stderr, "cpu_us %lld samples %ld\n",
                (long long)(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) * 1000000LL +
                    (long long)(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec),
                samples);
    return 0;
}
