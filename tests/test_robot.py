"""Unicycle kinematics against fine Euler integration; angle wrapping; action clipping."""

import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from autorl_nav.sim.robot import clip_action, unicycle_step, wrap_angle


@settings(max_examples=40, deadline=None)
@given(v=st.floats(-0.2, 1.0), w=st.floats(-1.0, 1.0), th=st.floats(-3.1, 3.1))
def test_arc_matches_fine_euler(v, w, th):
    pose = jnp.array([1.0, -2.0, th])
    got = np.asarray(unicycle_step(pose, jnp.float32(v), jnp.float32(w), 0.2))
    x, y, a = 1.0, -2.0, th
    for _ in range(2000):
        x, y, a = x + v * np.cos(a) * 1e-4, y + v * np.sin(a) * 1e-4, a + w * 1e-4
    assert np.allclose(got[:2], [x, y], atol=1e-4)
    assert abs(np.angle(np.exp(1j * (got[2] - a)))) < 1e-4


def test_wrap_angle_range():
    a = wrap_angle(jnp.linspace(-20, 20, 1001))
    assert float(a.min()) >= -np.pi and float(a.max()) < np.pi
    assert np.allclose(np.cos(np.asarray(a)), np.cos(np.linspace(-20, 20, 1001)), atol=1e-5)


def test_clip_action_bounds():
    out = np.asarray(clip_action(jnp.array([5.0, -3.0]), -0.2, 1.0, 1.0))
    assert out.tolist() == [1.0, -1.0]
    assert np.asarray(clip_action(jnp.array([-1.0, 0.5]), -0.2, 1.0, 1.0)).tolist() == [np.float32(-0.2), 0.5]
