"""Hostile toy targets and a slow toy property (a campaign plugin, loaded after the toy
plugin tests/unit/campaign/toys.py, whose family "toy.unit" and property "toy.poisoned" it
uses).

- ``hostile:killshrink``: evaluate(x) = x, except that on a one-case batch (the shrinker's
  calls) it kills its own process with SIGKILL once, while the file named by
  $ROBUSTRAY_HOSTILE_FLAG exists (it removes the file first): a worker killed in the middle
  of shrinking.
- ``hostile:breaks``: raises TargetUnusable on every call (a target that becomes unusable
  after it loaded).
- ``hostile.slowcheck``: toy.small whose check spends 2 s of the harness's own time before
  it asks the target.
- ``hostile.poison_first``: toy.small on a batch 0 whose first case is planted (2000.0):
  a misbehaving toy target dies on it, and bisection leaves every other case in a part whose
  own indices differ from the batch's.
"""

import os
import signal
import time

from harness.campaign import TargetUnusable, register_target
from harness.properties import get_property, register


class _KillShrink:
    capabilities = ()
    name = "killshrink"

    def evaluate(self, x):
        flag = os.environ.get("ROBUSTRAY_HOSTILE_FLAG")
        if x.size == 1 and flag and os.path.exists(flag):
            os.unlink(flag)
            os.kill(os.getpid(), signal.SIGKILL)
        return x.copy()


class _Breaks:
    capabilities = ()
    name = "breaks"

    def evaluate(self, x):
        raise TargetUnusable("hostile:breaks answered a mapping without 't'")


register_target("hostile:killshrink", _KillShrink)
register_target("hostile:breaks", _Breaks)


#: toy.small's class: the toy plugin, loaded before this one, is imported by its path (as a
#: plugin, not as a module), so its classes are reached through the registry.
Small = type(get_property("toy.small"))


@register
class SlowCheck(Small):
    id = "hostile.slowcheck"
    claim = "The toy target's value is below 10; the check takes 2 s of its own first."
    precisions = ("float32",)

    def check(self, batch, target):
        time.sleep(2.0)  # the harness's own work (an exact oracle on a large case)
        return super().check(batch, target)


@register
class PoisonFirst(Small):
    id = "hostile.poison_first"
    claim = "The toy target's value is below 10, on a batch whose first case is planted."
    precisions = ("float32",)
    family_params = {"toy.unit": {"poison": [[0, 0, 2000.0]]}}
