"""Scene geometry, fatigue colours and the live view (with a stand-in for the closed loop)."""

from __future__ import annotations

import socket
import types
import urllib.request

import numpy as np
import pytest

from hneuro.control.reference import Reference
from hneuro.io.scenario import Scenario
from hneuro.viz.colours import FATIGUED_RGB, FRESH_RGB, fatigue_rgb, freshness
from hneuro.viz.live import LiveView
from hneuro.viz.scene import LegKinematics


def test_pose_matches_the_leg_model(viz_system):
    kin = LegKinematics(viz_system.leg.urdf)
    q = np.array([0.3, 0.6, -0.2])
    kin.poses(q)
    toe = kin.data.oMf[kin.model.getFrameId("toe")].translation
    assert np.allclose([toe[0], toe[2]], viz_system.leg.fk(q), atol=1e-12)
    assert {s.link for s in kin.shapes} == {"pelvis", "thigh", "shank", "foot"}
    assert [p.split("/")[1] for p in kin.fatigue_paths()] == ["shank", "foot"]


def test_cylinders_hang_along_the_segment(viz_system):
    kin = LegKinematics(viz_system.leg.urdf)
    poses = kin.poses(np.zeros(3))
    thigh = next(s for s in kin.shapes if s.link == "thigh" and s.kind == "cylinder")
    T = poses[kin.path(thigh)]
    # meshcat's cylinder axis is its local y: at q = 0 the thigh hangs straight down (world z)
    assert abs(T[:3, 1] @ [0, 0, 1]) == pytest.approx(1.0)
    assert T[2, 3] == pytest.approx(-thigh.size[1] / 2)  # centred half a thigh below the hip


def test_fatigue_colour_runs_fresh_to_fatigued():
    mu0, fresh = {"pf": 0.6, "df": 0.5}, {"pf": 0.8, "df": 0.7}
    assert freshness(fresh, fresh, mu0) == 1.0
    assert freshness({"pf": 0.7, "df": 0.7}, fresh, mu0) == pytest.approx(0.5)
    assert freshness({"pf": 0.8, "df": 0.45}, fresh, mu0) == 0.0  # the worse muscle counts
    assert np.allclose(fatigue_rgb(1.0), FRESH_RGB) and np.allclose(fatigue_rgb(0.0), FATIGUED_RGB)
    # μ(t0) at the floor (as in a scenario with μ₀ = μ_initial): fresh only while above it
    assert freshness({"pf": 0.6, "df": 0.6}, {"pf": 0.6, "df": 0.6}, {"pf": 0.6, "df": 0.6}) == 0


@pytest.fixture
def fake_loop(viz_system):
    """The attributes LiveView reads from a ClosedLoop, without building the MPC."""
    smp = Reference(viz_system).sample(np.arange(0.0, 0.7, 0.02))
    grid = types.SimpleNamespace(z=smp.z)
    return types.SimpleNamespace(
        system=viz_system, obstacle=(smp.z[10] - [0.0, 0.02], 0.04),
        controller=types.SimpleNamespace(grid=grid), scenario=Scenario(), samples=smp,
        initial_state=lambda: np.r_[smp.q[0], smp.dq[0], smp.a[0], 1.0, 1.0, 0.7, 0.7])


def test_live_view_serves_and_updates(fake_loop):
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    taken = busy.getsockname()[1]
    view = LiveView(fake_loop, port=taken)
    try:
        assert view.url.startswith("http://127.0.0.1:") and f":{taken}/" not in view.url
        assert f"port {taken} is busy" in view.note
        with urllib.request.urlopen(view.url, timeout=5) as page:
            assert b"meshcat" in page.read().lower()
        smp = fake_loop.samples
        for k in range(5):
            s = np.r_[smp.q[k], smp.dq[k], smp.a[k], 1.0, 1.0, 0.7, 0.7]
            view.update(k, s, None, smp.z[k:k + 7] if k % 2 else None)
        assert len(view._toe) == 5
        assert np.allclose(view._toe[-1], fake_loop.system.leg.fk(smp.q[4]))
    finally:
        view.close()
        busy.close()
    assert view.vis.window.server_proc.poll() is not None  # the server is gone
