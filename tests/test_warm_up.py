"""The warm-up (:mod:`dtapp.controller.warm_up`): in a fresh process, after it, the batches
of a service planning by hub compile no kernel, the search with traffic included."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent(
    """
    import json, sys
    import taichi.lang.kernel_impl as kernel_impl
    from dtapp import parse_scenario
    from dtapp.controller import Controller, ControllerConfig
    from dtapp.controller.warm_up import warm_up
    from tests import builders as b

    compiled = []
    materialize = kernel_impl.Kernel.materialize

    def counting(self, key=None, args=None, arg_features=None):
        known = (key or (self.func, 0, self.autodiff_mode)) in self.compiled_kernels
        materialize(self, key, args, arg_features)
        if not known:
            compiled.append(self.func.__name__)

    kernel_impl.Kernel.materialize = counting
    config = ControllerConfig(initial="by-hub")
    the_map = parse_scenario(b.scenario([], shape=(12, 12, 3)))
    warm_up(the_map, config)
    during = list(compiled)
    compiled.clear()
    controller = Controller(the_map, config)
    request = lambda t, uid, hub, there: {"t": t, "type": "request", "uav": b.uav(
        uid, hub, there, t_init=t + 2.0, radius=0.4)}
    first = controller.submit_batch([request(0.0, "a", (0, 0, 0), (11, 11, 0))])
    second = controller.submit_batch([request(1.0, "b", (11, 11, 0), (0, 0, 0)),
                                      request(1.0, "c", (0, 11, 0), (11, 0, 0))])
    states = [d.to_json()["event"] for d in first + second]
    print(json.dumps({"during": during, "after": compiled, "states": states}))
    """
)


def test_warm_up_compiles_the_search_with_traffic() -> None:
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=600, check=True
    )
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert "search_traffic" in report["during"]
    assert report["states"] == ["accepted"] * 3
    assert report["after"] == []
