"""Composites and decorators: py_trees' own where they are right, clock-aware ones where
py_trees reads the wall clock (its Timeout and Timer do; a mission must run on robot time)."""

from __future__ import annotations

import py_trees
from py_trees.common import ParallelPolicy, Status

from ..specs import REQUIRED, Param, node
from .base import NodeBuild

PARALLEL_POLICIES = ("success_on_all", "success_on_one", "success_on_selected")

MEMORY = Param("memory", "bool", REQUIRED, "",
               "true: resume at the running child; false: start from the first child every tick")


@node("sequence", "composite", (MEMORY,),
      doc="Tick children in order; fail at the first failure, succeed when all succeed.")
def sequence(b: NodeBuild):
    return py_trees.composites.Sequence(b.name, memory=b.params["memory"], children=b.children)


@node("selector", "composite", (MEMORY,),
      doc="Tick children in order; succeed at the first success, fail when all fail.")
def selector(b: NodeBuild):
    return py_trees.composites.Selector(b.name, memory=b.params["memory"], children=b.children)


@node("parallel", "composite", (
    Param("policy", "str", REQUIRED, "", "when the parallel succeeds", choices=PARALLEL_POLICIES),
    Param("synchronise", "bool", False, "", "do not re-tick children that already succeeded"),
    Param("selected", "list", [], "", "names of the children that must succeed (success_on_selected)"),
), doc="Tick every child each tick; any failure fails it; success by its policy.")
def parallel(b: NodeBuild):
    policy = b.params["policy"]
    synchronise = b.params["synchronise"]
    if policy == "success_on_all":
        p: ParallelPolicy.Base = ParallelPolicy.SuccessOnAll(synchronise=synchronise)
    elif policy == "success_on_one":
        p = ParallelPolicy.SuccessOnOne()
    else:
        names = set(b.params["selected"])
        chosen = [c for c in b.children if c.name in names]
        p = ParallelPolicy.SuccessOnSelected(children=chosen, synchronise=synchronise)
    return py_trees.composites.Parallel(b.name, policy=p, children=b.children)


@node("retry", "decorator", (
    Param("attempts", "int", REQUIRED, "", "failures allowed before failing", minimum=1),),
    doc="Re-run the child after a failure, up to `attempts` failures.")
def retry(b: NodeBuild):
    return py_trees.decorators.Retry(b.name, b.children[0], num_failures=b.params["attempts"])


@node("repeat", "decorator", (
    Param("times", "int", REQUIRED, "", "successes needed; -1 repeats for ever", minimum=-1),),
    doc="Re-run the child after each success until it has succeeded `times` times.")
def repeat(b: NodeBuild):
    return py_trees.decorators.Repeat(b.name, b.children[0], num_success=b.params["times"])


@node("inverter", "decorator", doc="Swap SUCCESS and FAILURE.")
def inverter(b: NodeBuild):
    return py_trees.decorators.Inverter(b.name, b.children[0])


@node("force_success", "decorator", doc="SUCCESS whatever the child ends with.")
def force_success(b: NodeBuild):
    return _ForceStatus(b.name, b.children[0], Status.SUCCESS)


@node("force_failure", "decorator", doc="FAILURE whatever the child ends with.")
def force_failure(b: NodeBuild):
    return _ForceStatus(b.name, b.children[0], Status.FAILURE)


@node("one_shot", "decorator", (
    Param("on", "str", "success", "", "latch after the child's first success, or first completion",
          choices=("success", "completion")),),
    doc="Run the child to completion once, then return that result for ever.")
def one_shot(b: NodeBuild):
    policy = (py_trees.common.OneShotPolicy.ON_COMPLETION if b.params["on"] == "completion"
              else py_trees.common.OneShotPolicy.ON_SUCCESSFUL_COMPLETION)
    return py_trees.decorators.OneShot(b.name, b.children[0], policy=policy)


@node("wait_for", "decorator", (
    Param("status", "str", "success", "", "the child result to wait for", choices=("success", "failure")),),
    doc="RUNNING until the child returns `status` (a condition that blocks).")
def wait_for(b: NodeBuild):
    status = {"success": Status.SUCCESS, "failure": Status.FAILURE}[b.params["status"]]
    return py_trees.decorators.Condition(b.name, b.children[0], status=status)


@node("guard", "composite", child_count=(2, 2),
      doc="Eternal guard: children [condition, task]; the condition is checked every tick and the "
          "task is stopped (FAILURE) as soon as it fails.")
def guard(b: NodeBuild):
    """Eternal guard: the first child is the condition, checked every tick; the second the task."""
    return Guard(b.name, b.children)


class Guard(py_trees.composites.Composite):
    """Children [condition, task]: every tick the condition runs first; while it succeeds the
    task is ticked and its status returned; the moment it fails (or runs) the task is stopped
    and the guard returns that. (py_trees' EternalGuard takes a callable, not a behaviour.)"""

    def __init__(self, name, children):
        super().__init__(name=name, children=children)

    def tick(self):
        if self.status != Status.RUNNING:
            self.initialise()
        condition, task = self.children
        yield from condition.tick()
        if condition.status != Status.SUCCESS:
            if task.status == Status.RUNNING:
                task.stop(Status.INVALID)
            self.feedback_message = f"condition {condition.name} is {condition.status.value}"
            self.status = Status.FAILURE if condition.status == Status.FAILURE else Status.RUNNING
            if self.status != Status.RUNNING:
                self.stop(self.status)
            yield self
            return
        yield from task.tick()
        self.status = task.status
        if self.status != Status.RUNNING:
            self.stop(self.status)
        yield self


@node("timeout", "decorator", (
    Param("duration", "float", REQUIRED, "s", "robot time the child may run", minimum=0.0),),
    doc="FAILURE when the child runs longer than `duration` seconds of robot time (sim time in sim).")
def timeout(b: NodeBuild):
    return ClockTimeout(b.name, b.children[0], b.params["duration"])


@node("rate_limit", "decorator", (
    Param("period", "float", REQUIRED, "s", "least robot time between two ticks of the child", minimum=0.0),),
    doc="Tick a running child at most once per `period` seconds of robot time.")
def rate_limit(b: NodeBuild):
    return RateLimit(b.name, b.children[0], b.params["period"])


class _ForceStatus(py_trees.decorators.Decorator):
    """Report `status` when the child finishes, whatever it returned (RUNNING passes through)."""

    def __init__(self, name, child, status: Status):
        super().__init__(name=name, child=child)
        self._status = status

    def update(self) -> Status:
        if self.decorated.status == Status.RUNNING:
            return Status.RUNNING
        self.feedback_message = f"{self.decorated.status.value} forced to {self._status.value}"
        return self._status


class _ClockDecorator(py_trees.decorators.Decorator):
    """A decorator that reads the run's clock (robot time), taken from the context at setup."""

    def __init__(self, name, child):
        super().__init__(name=name, child=child)
        self.ctx = None

    def setup(self, **kwargs) -> None:
        self.ctx = kwargs.get("context")

    def now(self) -> float:
        return self.ctx.now() if self.ctx is not None else 0.0


class ClockTimeout(_ClockDecorator):
    """FAILURE when the child is still RUNNING `duration` seconds of robot time after it began."""

    def __init__(self, name, child, duration: float):
        super().__init__(name, child)
        self.duration = duration
        self._start: float = None  # type: ignore[assignment]  # set in initialise(), before any update()

    def initialise(self) -> None:
        self._start = self.now()

    def update(self) -> Status:
        elapsed = self.now() - self._start
        if self.decorated.status == Status.RUNNING and elapsed >= self.duration:
            self.feedback_message = f"timed out after {elapsed:.2f} s (limit {self.duration:g} s)"
            self.decorated.stop(Status.INVALID)
            return Status.FAILURE
        self.feedback_message = f"{elapsed:.2f} / {self.duration:g} s"
        return self.decorated.status


class RateLimit(_ClockDecorator):
    """Tick the child at most once every `period` seconds of robot time; RUNNING in between."""

    def __init__(self, name, child, period: float):
        super().__init__(name, child)
        self.period = period
        self._last = None

    def tick(self):
        now = self.now()
        if self._last is not None and now - self._last < self.period and self.decorated.status == Status.RUNNING:
            # Skip the child this tick: report RUNNING without ticking it.
            if self.status != Status.RUNNING:
                self.status = Status.RUNNING
            yield self
            return
        self._last = now
        yield from super().tick()

    def update(self) -> Status:
        return self.decorated.status
