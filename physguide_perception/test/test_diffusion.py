import numpy as np
import pytest

from physguide_perception.diffusion import MotionScheduler, SchedulerConfig, SchedulerError


def test_step_before_set_timesteps_is_a_clear_error():
    s = MotionScheduler()
    with pytest.raises(SchedulerError, match='set_timesteps'):
        s.step(np.zeros(3), 999, np.zeros(3))


@pytest.mark.parametrize('schedule', ['linear', 'cosine'])
def test_add_noise_ends(schedule):
    s = MotionScheduler(SchedulerConfig(schedule=schedule))
    rng = np.random.default_rng(0)
    x0, noise = rng.normal(size=(24, 147)), rng.normal(2.0, 0.5, size=(24, 147))
    np.testing.assert_allclose(s.add_noise(x0, noise, 0), x0, atol=0.05)       # sqrt(1 - a_0) = 0.01
    assert np.abs(s.add_noise(x0, noise, 999) - noise).max() < 0.1   # the encoded distribution
    assert np.all(np.diff(s.alphas_cumprod) < 0)


def test_few_step_reverse_with_a_perfect_denoiser_recovers_x0():
    s = MotionScheduler()
    s.set_timesteps(5)
    assert list(s.timesteps) == [999, 749, 500, 250, 0]
    rng = np.random.default_rng(1)
    x0 = rng.normal(size=(24, 147))
    eps = rng.normal(0.5, 0.3, size=x0.shape)            # noise from an encoded Gaussian
    x = s.add_noise(x0, eps, 999)
    for t in s.timesteps:
        out = s.step(x0, int(t), x)                        # the denoiser predicts x0 exactly
        t_prev = s.previous_timestep(int(t))
        if t_prev >= 0:                                    # DDIM keeps the same noise direction
            np.testing.assert_allclose(out.prev_sample, s.add_noise(x0, eps, t_prev), atol=1e-9)
        x = out.prev_sample
    np.testing.assert_allclose(x, x0, atol=1e-9)


def test_eta_needs_noise_and_bad_arguments_fail():
    s = MotionScheduler(SchedulerConfig(eta=1.0))
    s.set_timesteps(3)
    with pytest.raises(SchedulerError, match='needs noise'):
        s.step(np.zeros(2), 999, np.ones(2))
    out = s.step(np.zeros(2), 999, np.ones(2), noise=np.ones(2))
    assert np.all(np.isfinite(out.prev_sample))
    with pytest.raises(ValueError):
        s.set_timesteps(0)
    with pytest.raises(SchedulerError, match='not in the inference schedule'):
        s.step(np.zeros(2), 5, np.ones(2))
    with pytest.raises(ValueError, match='unknown schedule'):
        MotionScheduler(SchedulerConfig(schedule='sigmoid'))


def test_a_chain_can_start_part_way_down_the_noise_schedule():
    from physguide_perception.diffusion import MotionScheduler
    s = MotionScheduler()
    s.set_timesteps(5)
    assert list(s.timesteps) == [999, 749, 500, 250, 0]
    s.set_timesteps(5, start=0.25)
    assert list(s.timesteps) == [250, 188, 125, 62, 0]
    s.set_timesteps(3, start=0.001)              # never fewer distinct timesteps than steps
    assert list(s.timesteps) == [2, 1, 0]
    for bad in (0.0, 1.5):
        with pytest.raises(ValueError):
            s.set_timesteps(5, start=bad)
