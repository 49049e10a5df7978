"""The FRF monitor node's ``inputs`` status names each rejection by its own reason, count and age
(issue 20, hostile 10), over real Fast DDS: one malformed message is an ERROR once, not for every
later rejected sample; bad temperatures and speeds are counted and reported, not OK."""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np
from helpers import FrfNodeHarness
from helpers import status_values as kv

OK, WARN, ERROR = b"\x00", b"\x01", b"\x02"
FS = 2000.0
FAST = {"diagnostics_period_s": 0.1, "stale_after_s": 30.0}


def _rows(h: FrfNodeHarness, t: np.ndarray, q: np.ndarray) -> None:
    h.batch(h.pub_fb, t, q, q)
    h.batch(h.pub_ab, t, q, q)


def test_one_malformed_message_is_an_error_once_then_each_reason_by_its_count(
    ros_context: Any,
) -> None:
    h = FrfNodeHarness(ros_context, FAST)
    try:
        t = 10.0 + np.arange(200) / FS
        h.batch(h.pub_fb, t, np.ones(200), np.ones(200), label="t,l,r")  # malformed
        st = h.wait_status("inputs", lambda s: s.level == ERROR)
        assert st.message == "1 malformed messages", st.message
        _rows(h, t, np.ones(200))
        h.wait_status("inputs", lambda s: s.level == OK)
        # Later a NaN force sample: a WARN naming its reason, not the malformed ERROR again.
        q = np.ones(200)
        q[7] = math.nan
        t2 = t + 0.1
        h.batch(h.pub_fb, t2, q, np.ones(200))
        h.batch(h.pub_ab, t2, np.ones(200), np.ones(200))
        st = h.wait_status("inputs", lambda s: s.level != OK)
        assert st.level == WARN, st.message
        # the NaN force is rejected; its two accelerations and the other force lose their partner
        assert st.message.startswith("4 samples rejected (")
        assert "nonfinite 1" in st.message
        assert "unmatched 3" in st.message
        values = kv(st)
        assert float(values["rejected.nonfinite.age_s"]) < 1.0
        assert float(values["rejected.malformed.age_s"]) > float(
            values["rejected.nonfinite.age_s"]
        )
        assert values["malformed./" + h.namespace.strip("/") + "/contact_force/batch"] == "1"
    finally:
        h.close()


def test_bad_temperatures_and_speeds_are_counted_and_reported(ros_context: Any) -> None:
    """20 NaN temperatures and 5 speeds of 1e9 m/s: WARN statuses naming both reasons with
    their counts (they said OK)."""
    h = FrfNodeHarness(ros_context, FAST)
    try:
        t = 1.0 + np.arange(4000) / FS
        _rows(h, t, np.ones(t.size))  # the signals flow: inputs OK
        h.wait_status("inputs", lambda s: s.level == OK)
        start = len(h.diag)
        for k in range(20):
            h.condition("temperature", 1.0 + 0.1 * k, math.nan)
        for k in range(5):
            h.condition("vehicle/twist", 1.0 + 0.1 * k, 1e9)
        _rows(h, t + 2.0, np.ones(t.size))
        conditions = h.node.pipeline.conditions.channels
        h.spin(
            lambda: (
                conditions["temperature"].rejected.get("nonfinite", 0) == 20
                and conditions["speed"].rejected.get("out_of_range", 0) == 5
            )
        )
        h.wait_status("inputs", lambda s: kv(s)["rejected"] == "25")
        h.wait_status("inputs", lambda s: True)  # one more: every rejection reported by now
        counts = {"temperature.nonfinite": 0, "speed.out_of_range": 0}
        for arr in h.diag[start:]:
            for st in arr.status:
                if st.name.endswith(": inputs"):
                    for reason in counts:
                        m = re.search(rf"{re.escape(reason)} (\d+)", st.message)
                        if m:
                            assert st.level == WARN, st.message
                            counts[reason] += int(m.group(1))
        assert counts == {"temperature.nonfinite": 20, "speed.out_of_range": 5}
    finally:
        h.close()
