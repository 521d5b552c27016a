"""Real-time scheduling where the process may have it: SCHED_FIFO, affinity, memory, latency.

Linux only; standard library only.  Each request is tried on its own and what was refused is
kept with the reason, so a node can report exactly what it got and run on without the rest.
SCHED_FIFO needs root, CAP_SYS_NICE or an rtprio limit (``limits.conf``:
``@realtime - rtprio 90``); locking memory needs CAP_IPC_LOCK or an unlimited memlock limit
(``@realtime - memlock unlimited``), and is not tried under a finite limit, where
``mlockall(MCL_FUTURE)`` would make the process's later allocations fail.

The latency bound is the kernel's PM QoS request (``/dev/cpu_dma_latency``, root by default):
while a process holds the device open with a value written, no CPU enters an idle state that
takes longer than that to leave; the kernel drops the request when the file closes, at exit
included.  Bare-metal rig PCs hold it at 0 to keep CPUs out of deep C-states, as ``cyclictest``
does.  On a virtual machine it matters more: with the ``haltpoll`` idle driver and
``guest_halt_poll_ns=0`` an idle virtual CPU halts, which hands its physical CPU back to the
host, and every wake-up (a 1 ms timer) then waits for the host to run it again; held at 0,
idle CPUs poll instead (measured: docs/running.md, ``bench/bench_wakeup.py``).

The project's order of priorities (higher preempts lower): the plant's timing thread, then the
CAN bridges, then the controller, then the logger.  The kernel's RT throttling
(``sched_rt_runtime_us``, 95% by default) still leaves the rest of the machine its share.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
import ctypes
from dataclasses import dataclass, field
import gc
import os
import resource
import struct
import time

#: Default SCHED_FIFO priority of each role (0: normal scheduling).
PRIORITIES = {'plant': 80, 'bridge': 70, 'controller': 60, 'logger': 50, 'monitor': 40}
#: mlockall flags (sys/mman.h).
MCL_CURRENT, MCL_FUTURE = 1, 2
#: The kernel's PM QoS device for the CPUs' wake-up latency (docs/running.md).
CPU_LATENCY_DEVICE = '/dev/cpu_dma_latency'
#: Open latency requests; each lasts until its file is closed (here: until the process ends).
_latency_holds: list[int] = []


@dataclass(frozen=True)
class RealtimeGrant:
    """What a process or thread got.

    Attributes:
        priority: the real-time priority in force, 0 for normal scheduling.
        policy: SCHED_RR for a whole process, SCHED_FIFO for one thread (see request).
        cpus: the CPUs it may run on.
        memory_locked: True if mlockall succeeded.
        refused: what was asked for and not given, each with the reason.

    """

    priority: int
    cpus: tuple[int, ...]
    memory_locked: bool
    refused: tuple[str, ...] = field(default=())
    policy: str = 'SCHED_FIFO'
    cpu_latency_us: int | None = None

    def describe(self) -> str:
        """One line for /diagnostics and the demo summary."""
        policy = f'{self.policy} {self.priority}' if self.priority else 'SCHED_OTHER'
        text = (f'{policy}, cpus {",".join(map(str, self.cpus))}, memory '
                f'{"locked" if self.memory_locked else "not locked"}')
        if self.cpu_latency_us is not None:
            text += f', cpu latency <= {self.cpu_latency_us} us'
        return text + (f' (refused: {"; ".join(self.refused)})' if self.refused else '')


def hold_cpu_latency(latency_us: int, device: str = CPU_LATENCY_DEVICE) -> str | None:
    """Ask that no CPU takes longer than ``latency_us`` to wake while this process runs.

    The request is held until the process ends (see the module docstring).  Returns None if
    it is held, or why it is not (the device missing or not writable: not root).
    """
    if latency_us < 0:
        raise ValueError(f'cpu latency {latency_us} us: must be >= 0')
    try:
        fd = os.open(device, os.O_WRONLY | os.O_CLOEXEC)
    except OSError as err:
        return f'cpu latency {latency_us} us: {device}: {err.strerror or err}'
    try:
        os.write(fd, struct.pack('=i', latency_us))
    except OSError as err:
        os.close(fd)
        return f'cpu latency {latency_us} us: writing {device}: {err.strerror or err}'
    _latency_holds.append(fd)
    return None


def _threads() -> list[int]:
    try:
        return [int(t) for t in os.listdir('/proc/self/task')]
    except OSError:
        return [0]


def _may_lock_memory() -> str | None:
    """Why mlockall is not tried here, or None if it may be."""
    soft, _ = resource.getrlimit(resource.RLIMIT_MEMLOCK)
    if os.geteuid() == 0 or soft == resource.RLIM_INFINITY:
        return None
    return f'RLIMIT_MEMLOCK is {soft} B (not unlimited)'


def request(priority: int, *, cpus: list[int] | None = None, lock_memory: bool = True,
            whole_process: bool = True, reset_on_fork: bool = False,
            cpu_latency_us: int = -1) -> RealtimeGrant:
    """Ask for real-time ``priority`` (0: none), the ``cpus`` (None or []: all), locked memory.

    With ``cpu_latency_us`` >= 0, also that bound on the CPUs' wake-up latency
    (:func:`hold_cpu_latency`).

    With ``whole_process`` every thread that exists now is moved (DDS starts its receive
    threads before a node reads its parameters), under SCHED_RR; threads started later inherit
    the policy of the thread that starts them.  Round-robin, because those threads include
    DDS's own, and one of them can wait on another by spinning: under SCHED_FIFO on one CPU
    the spinner never yields to an equal, and the process hangs (a plant pinned to one CPU
    did not stop on SIGINT, its ``dds.asyn`` thread at 95% of the CPU).  SCHED_RR hands the
    CPU to the next equal after each 100 ms slice.  Otherwise only the calling thread is moved,
    under SCHED_FIFO: a thread of our own (the plant's timing thread) that never spins on
    another.  ``reset_on_fork``
    (for a process that starts others, such as a demo) makes every task it creates, threads
    included, start with normal scheduling.
    """
    refused: list[str] = []
    targets = _threads() if whole_process else [0]
    if cpus:
        try:
            for tid in targets:
                os.sched_setaffinity(tid, set(cpus))
        except (OSError, ValueError) as err:
            refused.append(f'cpu affinity {cpus}: {err}')
    # Memory first, at normal priority: mlockall faults in every mapped page (100 MB and
    # more for a Python node), and done at SCHED_FIFO that work counts against the kernel's
    # RT budget, which a few nodes starting at once could use up (RT throttling then stops
    # every real-time task on that CPU, the plant's timing thread among them).
    locked = False
    if lock_memory:
        why = _may_lock_memory()
        if why is None:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
                locked = True
            else:
                refused.append(f'mlockall: {os.strerror(ctypes.get_errno())}')
        else:
            refused.append(f'mlockall: {why}')
    latency: int | None = None
    if cpu_latency_us >= 0:
        why = hold_cpu_latency(cpu_latency_us)
        if why is None:
            latency = cpu_latency_us
        else:
            refused.append(why)
    got = 0
    policy, policy_id = (('SCHED_RR', os.SCHED_RR) if whole_process
                         else ('SCHED_FIFO', os.SCHED_FIFO))
    if priority:
        try:
            flags = os.SCHED_RESET_ON_FORK if reset_on_fork else 0
            for tid in targets:
                os.sched_setscheduler(tid, policy_id | flags, os.sched_param(priority))
            got = priority
        except OSError as err:
            refused.append(f'{policy} {priority}: {err.strerror or err}')
            for tid in targets:  # all or nothing: no half-real-time process
                try:
                    os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
                except OSError:
                    pass
    return RealtimeGrant(priority=got, cpus=tuple(sorted(os.sched_getaffinity(0))),
                         memory_locked=locked, refused=tuple(refused), policy=policy,
                         cpu_latency_us=latency)


def relinquish(*, unlock_memory: bool) -> None:
    """Give up what :func:`request` got for the calling thread, before a real-time task ends.

    An ending process still has work to do (Python's finalization, freeing every page, a
    locked one page by page), and at SCHED_FIFO it does it ahead of every task of lower
    priority on its CPU: the controller and the bridges, at the moment they have to notice
    that the rig is gone.  Normal scheduling, and with ``unlock_memory`` munlockall (only for
    a process of its own: in a node's thread, the node's memory stays as the node locked it).
    """
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:
        pass
    if unlock_memory:
        ctypes.CDLL(None, use_errno=True).munlockall()


class GcPauses:
    """The garbage collector's pauses in this process: a real-time thread waits them out.

    A collection runs in whichever thread allocates when it falls due and holds the GIL to the
    end, so every other Python thread of the process (the plant's timing thread among them)
    waits for it.  A full (generation 2) collection scans every object alive: after the imports
    of rclpy, numpy and cantools that took tens of milliseconds.  :meth:`freeze` moves what
    start-up made into the permanent generation, which collections do not scan, so the ones
    that follow look only at what the run itself allocates.
    """

    def __init__(self) -> None:
        self.worst_ns = 0
        self.full_collections = 0
        #: Every pause since the process started, summed [ns]: what a timed call subtracts.
        self.total_ns = 0
        self._started = 0
        gc.callbacks.append(self._on)

    def _on(self, phase: str, info: dict[str, int]) -> None:
        if phase == 'start':
            self._started = time.perf_counter_ns()
            return
        pause = time.perf_counter_ns() - self._started
        self.total_ns += pause
        self.worst_ns = max(self.worst_ns, pause)
        if info.get('generation') == 2:
            self.full_collections += 1

    def freeze(self) -> None:
        """Collect once, then exempt every object alive now from later collections.

        The figures start afresh: that collection is part of start-up, not of the run.
        """
        gc.collect()
        gc.freeze()
        self.worst_ns = 0
        self.full_collections = 0

    def describe(self) -> str:
        """The worst pause and the count of full collections, for /diagnostics."""
        return f'{self.worst_ns * 1e-6:.2f} ms worst, {self.full_collections} full'


#: This process's pauses (one collector a process).
GC = GcPauses()


class _StatFile:
    """/proc/stat kept open: a ``pread`` from its start costs half of open, read and close.

    Only /proc/stat itself is kept open (a test's file is opened on each read).
    """

    KEPT = '/proc/stat'

    def __init__(self) -> None:
        self._fd: int | None = None

    def cpu_lines(self, path: str) -> list[str]:
        """The file's leading ``cpu`` lines (OSError if it cannot be read)."""
        if path != self.KEPT:
            fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
            try:
                return self._read(fd)
            finally:
                os.close(fd)
        if self._fd is None:
            self._fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
        return self._read(self._fd)

    @staticmethod
    def _read(fd: int) -> list[str]:
        size = 4096
        while True:
            text = os.pread(fd, size, 0).decode('ascii')
            # Whole lines only, unless the file ended inside this read.
            lines = text.split('\n') if len(text) < size else text.split('\n')[:-1]
            if len(text) < size or any(not line.startswith('cpu') for line in lines):
                break
            size *= 4  # more CPUs than one read holds
        found = []
        for line in lines:
            if not line.startswith('cpu'):
                break
            found.append(line)
        return found


_STAT = _StatFile()


def host_steal_ns(stat: str = '/proc/stat') -> int:
    """CPU time the hypervisor took from this machine's CPUs since boot [ns] (0 on bare metal).

    On a virtual machine the host can deschedule a virtual CPU while a real-time thread runs
    on it; no guest priority prevents that, and the guest sees the time as *steal*.
    ``/proc/stat`` counts it in clock ticks, so it resolves 1/CLK_TCK (10 ms) steps.  The sum
    over all CPUs: a figure for a summary, not for explaining one thread's silence
    (:func:`steal_by_cpu`, :class:`WaitSplit`).
    """
    try:
        lines = _STAT.cpu_lines(stat)
    except (OSError, UnicodeDecodeError):
        return 0
    fields = lines[0].split() if lines else []
    if len(fields) < 9 or fields[0] != 'cpu':
        return 0
    return int(fields[8]) * 1_000_000_000 // os.sysconf('SC_CLK_TCK')


def steal_by_cpu(stat: str = '/proc/stat') -> dict[int, int]:
    """Steal of each CPU since boot [ns]; {} where there is none.

    From the ``cpuN`` lines of /proc/stat (the 8th field, in clock ticks).  Per CPU, not the
    aggregate ``cpu`` line: steal on another CPU explains nothing of a thread's silence on this.
    """
    found: dict[int, int] = {}
    tick_ns = 1_000_000_000 // os.sysconf('SC_CLK_TCK')
    try:
        for line in _STAT.cpu_lines(stat):
            fields = line.split()
            if fields[0] != 'cpu' and len(fields) > 8:
                found[int(fields[0][3:])] = int(fields[8]) * tick_ns
    except (OSError, ValueError, UnicodeDecodeError):
        return {}
    return found


def _sched_getcpu() -> Callable[[], int] | None:
    try:
        fn = ctypes.CDLL(None, use_errno=True).sched_getcpu
    except (OSError, AttributeError):
        return None
    fn.restype, fn.argtypes = ctypes.c_int, []
    return fn


_GETCPU = _sched_getcpu()


def current_cpu(stat: str = '/proc/thread-self/stat') -> int:
    """The CPU the calling thread runs on, -1 if unknown.

    glibc's ``sched_getcpu`` (the vDSO: well under a microsecond, so a loop can ask every
    tick); without it, field 39 of the thread's stat (the CPU it last ran on).
    """
    if _GETCPU is not None and stat == '/proc/thread-self/stat':
        return int(_GETCPU())
    try:
        with open(stat, encoding='ascii') as f:
            return int(f.read().rsplit(')', 1)[1].split()[36])
    except (OSError, ValueError, IndexError):
        return -1


def steal_explains(late_ns: int, period_ns: int, stolen_ns: int, resolution_ns: int = 0) -> bool:
    """Whether ``stolen_ns`` of steal on the thread's CPU explains a wake-up ``late_ns`` late.

    The part beyond one period is what made it a miss; a steal of at least that part, capped
    at the lateness itself (a steal can explain no more than the time that passed), explains
    it.  /proc/stat counts steal in whole clock ticks (``resolution_ns``, 10 ms), each reading
    rounded down, so a difference of two readings may be short of the true steal by up to one
    tick: a counter that moved at all is given that tick.
    """
    if late_ns < period_ns or stolen_ns <= 0:
        return False
    return min(stolen_ns + resolution_ns, late_ns) >= late_ns - period_ns


def stolen_on(cpus: Iterable[int], before: Mapping[int, int], after: Mapping[int, int]) -> int:
    """The steal that ``cpus`` were counted between two readings of :func:`steal_by_cpu` [ns].

    The largest of theirs, not their sum: a thread runs on one CPU at a time, so steal on two
    CPUs at once explains no more of its silence than the larger of the two.  Unknown CPUs
    (none given, or -1) stand for every CPU that both readings have.
    """
    known = {c for c in cpus if c >= 0} or set(after)
    return max((after.get(c, 0) - before.get(c, 0) for c in known if c in before), default=0)


@dataclass(frozen=True)
class HostView:
    """What one thread can know of the machine at one moment: cheap enough for every sample.

    Attributes:
        at_ns: when it was read (wall clock) [ns].
        steal_ns: each CPU's steal since boot (:func:`steal_by_cpu`) [ns].
        cpu: the CPU the thread ran on (-1: unknown).
        ran_ns: the thread's time on a CPU since it started (:class:`ThreadSchedstat`) [ns].
        queued_ns: its time runnable in a run queue, waiting for a CPU [ns].

    """

    at_ns: int
    steal_ns: Mapping[int, int]
    cpu: int = -1
    ran_ns: int = 0
    queued_ns: int = 0

    def since(self, then: HostView) -> WaitSplit:
        """How the thread spent the time from ``then`` to this reading."""
        return WaitSplit(elapsed_ns=max(self.at_ns - then.at_ns, 0),
                         ran_ns=max(self.ran_ns - then.ran_ns, 0),
                         queued_ns=max(self.queued_ns - then.queued_ns, 0),
                         stolen_ns=stolen_on({then.cpu, self.cpu}, then.steal_ns, self.steal_ns),
                         stolen_any_ns=stolen_on((), then.steal_ns, self.steal_ns))


@dataclass(frozen=True)
class WaitSplit:
    """Where one thread's time between two :class:`HostView` readings went; the host's part.

    ``ran_ns`` the thread spent on a CPU (its own work), ``queued_ns`` runnable waiting for a
    CPU, and the rest (``unseen_ns``) asleep or not seen at all: a wake-up the guest delivered
    late, or a running task whose virtual CPU the host had taken (the guest counts neither).
    ``stolen_ns`` is the steal of the CPUs the thread ran on (:func:`stolen_on`), and
    ``stolen_any_ns`` the largest steal of any one CPU; both are capped at the elapsed time:
    no CPU loses more than the time that passed (the counter's rounding can say so).

    :meth:`host_ns` is the part the host explains.  Steal of the thread's own CPUs explains
    time it was not seen (its CPU was taken while it ran, or its wake-up waited for the CPU to
    run again).  Steal of *another* CPU explains only time it spent queued: the tasks of a
    stolen CPU are pulled onto this one (the RT scheduler pulls a queued task of higher
    priority to a CPU running a lower one), and they run ahead of it.  Another CPU's steal
    explains nothing of a thread that was running or asleep meanwhile.
    """

    elapsed_ns: int
    ran_ns: int
    queued_ns: int
    stolen_ns: int
    stolen_any_ns: int = 0

    def __post_init__(self) -> None:
        for name in ('stolen_ns', 'stolen_any_ns'):
            object.__setattr__(self, name, min(max(getattr(self, name), 0), self.elapsed_ns))

    @property
    def unseen_ns(self) -> int:
        """Neither on a CPU nor in a run queue [ns]."""
        return max(self.elapsed_ns - self.ran_ns - self.queued_ns, 0)

    def host_ns(self, resolution_ns: int = 0) -> int:
        """The host's part [ns]: own-CPU steal up to the unseen time, any CPU's up to the queued.

        Capped at the elapsed time.  A counter that moved at all is given ``resolution_ns`` for
        its rounding (see :func:`steal_explains`).
        """
        own = self.stolen_ns + resolution_ns if self.stolen_ns > 0 else 0
        any_cpu = self.stolen_any_ns + resolution_ns if self.stolen_any_ns > 0 else 0
        return min(min(self.unseen_ns, own) + min(self.queued_ns, any_cpu), self.elapsed_ns)

    def with_steal(self, later: WaitSplit) -> WaitSplit:
        """The split with the steal that ``later`` counted (same start, read after the episode).

        The steal of a stolen CPU is accounted late; the thread's own times stay the episode's.
        """
        return WaitSplit(self.elapsed_ns, self.ran_ns, self.queued_ns,
                         max(self.stolen_ns, later.stolen_ns),
                         max(self.stolen_any_ns, later.stolen_any_ns))

    def describe(self) -> str:
        """For a log line: ``ran 1.2 ms, queued 0.3 ms, neither 20.5 ms, steal 0 / 10 ms``."""
        return (f'ran {self.ran_ns * 1e-6:.1f} ms, queued {self.queued_ns * 1e-6:.1f} ms, '
                f'neither {self.unseen_ns * 1e-6:.1f} ms, steal of its CPUs '
                f'{self.stolen_ns * 1e-6:.0f} ms, of any CPU {self.stolen_any_ns * 1e-6:.0f} ms')


#: The steal counter's resolution: one clock tick of /proc/stat [ns].
STEAL_RESOLUTION_NS = 1_000_000_000 // os.sysconf('SC_CLK_TCK')
#: How long after a late event its cause is judged [ns].  A descheduled virtual CPU's steal is
#: accounted only at its next scheduler tick once it runs again, and /proc/stat shows it in
#: whole clock ticks: read at the late event itself, the counter may not have moved yet.
STEAL_SETTLE_NS = 30_000_000


class ThreadSchedstat:
    """The calling thread's scheduler accounting, in nanoseconds, cheap enough for every tick.

    ``()`` returns (time on a CPU, time runnable in a run queue, waiting for one) from
    ``/proc/thread-self/schedstat``.  The file is opened once, by the first call, in the thread
    that will read it (``thread-self`` is that thread), and re-read with ``pread``.  (0, 0)
    where there is none.  A sleep the guest's scheduler never saw end (a timer that fired late
    because the virtual CPU was not running) is in neither figure.
    """

    def __init__(self, path: str = '/proc/thread-self/schedstat') -> None:
        self._path = path
        self._fd: int | None = None

    def __call__(self) -> tuple[int, int]:
        """(on-CPU ns, run-queue ns) of the thread that opened the file."""
        try:
            if self._fd is None:
                self._fd = os.open(self._path, os.O_RDONLY)
            fields = os.pread(self._fd, 128, 0).split()
            return int(fields[0]), int(fields[1])
        except (OSError, ValueError, IndexError):
            return 0, 0


def host_view(schedstat: ThreadSchedstat | None = None, *,
              steal: Callable[[], dict[int, int]] = steal_by_cpu,
              cpu: Callable[[], int] = current_cpu,
              wall_ns: Callable[[], int] = time.time_ns) -> HostView:
    """Read a :class:`HostView` now, for the thread that owns ``schedstat`` (None: no schedstat).

    About 40 us, nearly all of it /proc/stat.
    """
    ran, queued = schedstat() if schedstat is not None else (0, 0)
    return HostView(at_ns=wall_ns(), steal_ns=steal(), cpu=cpu(), ran_ns=ran, queued_ns=queued)


# -- the kernel's softirq threads ----------------------------------------------------------------

#: The kernel threads that run deferred softirq work, one per CPU: received packets wait in
#: them when the kernel defers their processing (DDS over UDP loopback, CAN over udp_multicast).
SOFTIRQ_THREAD = 'ksoftirqd/'
#: The SCHED_FIFO priority a rig PC gives them: above every normal task (a busy loop cannot
#: hold packets back), below every real-time thread of this project (PRIORITIES).
SOFTIRQ_PRIORITY = 1


@dataclass(frozen=True)
class SoftirqThreads:
    """How the kernel's softirq threads are scheduled: pid -> (policy, priority)."""

    threads: dict[int, tuple[str, int]]

    @property
    def realtime(self) -> bool:
        """True if every one runs at a real-time policy."""
        return bool(self.threads) and all(p != 'SCHED_OTHER' for p, _ in self.threads.values())

    def describe(self) -> str:
        """For /diagnostics, e.g. ``SCHED_FIFO 1 (2 threads)``."""
        if not self.threads:
            return 'none found'
        kinds = sorted({f'{p} {n}' if p != 'SCHED_OTHER' else p
                        for p, n in self.threads.values()})
        text = f'{", ".join(kinds)} ({len(self.threads)} threads)'
        return text if self.realtime else text + ': deferred packets wait behind busy tasks'


def softirq_threads(proc: str = '/proc') -> SoftirqThreads:
    """Read each ``ksoftirqd/N`` thread's scheduling (any user may)."""
    names = {os.SCHED_FIFO: 'SCHED_FIFO', os.SCHED_RR: 'SCHED_RR'}
    found: dict[int, tuple[str, int]] = {}
    for entry in os.scandir(proc):
        if not entry.name.isdigit():
            continue
        try:
            with open(f'{entry.path}/comm', encoding='ascii') as f:
                if not f.read().startswith(SOFTIRQ_THREAD):
                    continue
            pid = int(entry.name)
            policy = os.sched_getscheduler(pid)
            found[pid] = (names.get(policy, 'SCHED_OTHER'), os.sched_getparam(pid).sched_priority)
        except (OSError, ValueError):
            continue
    return SoftirqThreads(found)


def raise_softirq_threads(priority: int = SOFTIRQ_PRIORITY) -> list[str]:
    """Put every ``ksoftirqd/N`` at SCHED_FIFO ``priority`` (needs root); what was refused.

    A machine setting, until reboot: ``.ci/run`` applies it where it runs as root, and a rig
    PC's set-up does (docs/running.md).  On a PREEMPT_RT kernel softirq work already runs in
    real-time threads.
    """
    refused = []
    for pid in softirq_threads().threads:
        try:
            os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(priority))
        except OSError as err:
            refused.append(f'ksoftirqd pid {pid}: {err.strerror or err}')
    return refused


def main(argv: list[str] | None = None) -> int:
    """Print the softirq threads' scheduling; with ``--raise-softirq``, raise it first.

    Exit status 1 if they stay below real time.
    """
    import argparse

    parser = argparse.ArgumentParser(prog='python -m rbla_ros.control.realtime',
                                     description=main.__doc__)
    parser.add_argument('--raise-softirq', action='store_true',
                        help=f'put ksoftirqd/N at SCHED_FIFO {SOFTIRQ_PRIORITY} (root)')
    args = parser.parse_args(argv)
    if args.raise_softirq:
        for line in raise_softirq_threads():
            print(f'refused: {line}')
    now = softirq_threads()
    print(f'softirq threads: {now.describe()}')
    return 0 if now.realtime else 1


if __name__ == '__main__':
    raise SystemExit(main())
