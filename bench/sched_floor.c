/* The scheduling floor of this machine, cyclictest-style: one thread under SCHED_FIFO,
 * pinned to one CPU, memory locked, wakes on an absolute CLOCK_MONOTONIC grid every
 * PERIOD_NS (clock_nanosleep TIMER_ABSTIME: a late wake-up does not shift the next one)
 * and records, per wake-up, when it was due and when it ran.
 *
 *   sched_floor PERIOD_NS COUNT PRIORITY CPU OUT_FILE [START_NS]
 *
 * OUT_FILE gets COUNT (or fewer, see below) pairs of int64 (due_ns, woke_ns) on CLOCK_MONOTONIC, the clock
 * Python's time.monotonic() reads, so a bench can put the floor beside its own times.
 * START_NS (CLOCK_MONOTONIC) is the first due time; default: 1 period from now. SIGTERM
 * or SIGINT end the run early: the wake-ups so far are written.
 * Its CPU time (user + system, us) goes to stderr as "cpu_us N". PRIORITY 0 = stay SCHED_OTHER; CPU -1 = no pinning. Built by bench/bench_sched_floor.py;
 * bench code, not ECU code (it has stdio and a heap). Exit 2 bad usage, 3 refused.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <sched.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <time.h>

static volatile sig_atomic_t stop_now;

static void on_term(int sig)
{
    (void)sig;
    stop_now = 1;
}

static int64_t ns_of(const struct timespec *t) { return (int64_t)t->tv_sec * 1000000000LL + t->tv_nsec; }

static struct timespec ts_of(int64_t ns)
{
    struct timespec t;
    t.tv_sec = (time_t)(ns / 1000000000LL);
    t.tv_nsec = (long)(ns % 1000000000LL);
    return t;
}

int main(int argc, char **argv)
{
    if (argc < 6) {
        fprintf(stderr, "usage: %s PERIOD_NS COUNT PRIORITY CPU OUT_FILE [START_NS]\n", argv[0]);
        return 2;
    }
    int64_t period = strtoll(argv[1], NULL, 10);
    long count = strtol(argv[2], NULL, 10);
    int prio = atoi(argv[3]);
    int cpu = atoi(argv[4]);
    if (period <= 0 || count <= 0) {
        fprintf(stderr, "sched_floor: PERIOD_NS and COUNT must be > 0\n");
        return 2;
    }
    if (cpu >= 0) {
        cpu_set_t set;
        CPU_ZERO(&set);
        CPU_SET(cpu, &set);
        if (sched_setaffinity(0, sizeof set, &set) != 0) {
            fprintf(stderr, "sched_floor: affinity %d: %s\n", cpu, strerror(errno));
            return 3;
        }
    }
    int64_t *rec = calloc((size_t)count * 2u, sizeof *rec);
    if (rec == NULL) {
        fprintf(stderr, "sched_floor: out of memory\n");
        return 3;
    }
    memset(rec, 0, (size_t)count * 2u * sizeof *rec); /* touch every page before locking */
    if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0)
        fprintf(stderr, "sched_floor: warning: mlockall: %s\n", strerror(errno));
    if (prio > 0) {
        struct sched_param sp;
        memset(&sp, 0, sizeof sp);
        sp.sched_priority = prio;
        if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0) {
            fprintf(stderr, "sched_floor: SCHED_FIFO %d: %s\n", prio, strerror(errno));
            return 3;
        }
    }
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_term;
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    int64_t due = argc > 6 ? strtoll(argv[6], NULL, 10) : ns_of(&now) + period;
    long n = 0;
    for (; n < count && !stop_now; n++) {
        struct timespec t = ts_of(due);
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &t, NULL) == EINTR && !stop_now) {
        }
        if (stop_now)
            break;
        clock_gettime(CLOCK_MONOTONIC, &now);
        rec[2 * n] = due;
        rec[2 * n + 1] = ns_of(&now);
        due += period;
    }
    struct rusage ru;
    if (getrusage(RUSAGE_SELF, &ru) == 0) /* the CPU a wake-up costs here, on stderr */
        fprintf(stderr, "cpu_us %lld\n",
                (long long)(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) * 1000000LL +
                    (long long)(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec));
    FILE *f = fopen(argv[5], "wb");
    if (f == NULL || fwrite(rec, sizeof *rec, (size_t)n * 2u, f) != (size_t)n * 2u) {
        fprintf(stderr, "sched_floor: cannot write %s\n", argv[5]);
        return 3;
    }
    fclose(f);
    free(rec);
    return 0;
}
