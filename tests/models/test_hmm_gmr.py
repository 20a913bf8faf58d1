"""HMM-GMR: equals plain GMR (gmr package) when A carries no information; reproduces demonstrations."""

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from lbg_net.models import forward_backward as fb
from lbg_net.models.hmm import GMMHMM
from lbg_net.models.hmm_gmr import HMMGMR

gmr = pytest.importorskip("gmr")


def uninformative_model(rng, n_states, n_dims):
    model = GMMHMM(n_states, 1, topology="ergodic")
    pi = rng.dirichlet(np.ones(n_states))
    model.startprob_, model.transmat_ = pi, np.tile(pi, (n_states, 1))  # A_ij = π_j
    model.weights_ = np.ones((n_states, 1))
    model.means_ = rng.normal(size=(n_states, 1, n_dims))
    a = rng.normal(size=(n_states, n_dims, n_dims))
    model.covars_ = (a @ np.swapaxes(a, 1, 2) + 0.3 * np.eye(n_dims))[:, None]
    return model


@pytest.mark.parametrize("seed,n_states,dim", [(0, 3, 1), (1, 6, 2), (2, 25, 1), (3, 4, 3)])
def test_degenerate_case_equals_gmr(seed, n_states, dim):
    rng = np.random.default_rng(seed)
    model = uninformative_model(rng, n_states, 2 * dim)
    pos, vel = np.arange(dim), np.arange(dim, 2 * dim)
    ours = HMMGMR(model, pos, vel, weights="input")
    oracle = gmr.GMM(
        n_components=n_states,
        priors=model.startprob_,
        means=model.means_[:, 0],
        covariances=model.covars_[:, 0],
    )
    for x in rng.normal(size=(30, 2 * dim)):
        theta_hat, theta_dot_hat = ours.step("rig", x[pos], x[vel])
        np.testing.assert_allclose(
            theta_hat, oracle.predict(vel, x[None, vel])[0], rtol=1e-9, atol=1e-12
        )
        np.testing.assert_allclose(
            theta_dot_hat, oracle.predict(pos, x[None, pos])[0], rtol=1e-9, atol=1e-12
        )


def test_joint_weights_degenerate_case_equals_responsibility_weighted_conditionals():
    rng = np.random.default_rng(7)
    model = uninformative_model(rng, 5, 2)
    ours = HMMGMR(model, [0], [1], weights="joint")
    mu, cov, pi = model.means_[:, 0], model.covars_[:, 0], model.startprob_
    for x in rng.normal(size=(20, 2)):
        dens = np.array([multivariate_normal(mu[i], cov[i]).pdf(x) for i in range(5)])
        h = pi * dens / np.sum(pi * dens)
        want_pos = np.sum(h * (mu[:, 0] + cov[:, 0, 1] / cov[:, 1, 1] * (x[1] - mu[:, 1])))
        want_vel = np.sum(h * (mu[:, 1] + cov[:, 1, 0] / cov[:, 0, 0] * (x[0] - mu[:, 0])))
        theta_hat, theta_dot_hat = ours.step(0, x[:1], x[1:])
        assert theta_hat[0] == pytest.approx(want_pos, rel=1e-9)
        assert theta_dot_hat[0] == pytest.approx(want_vel, rel=1e-9)


def demonstrations(rng, n, dt=0.02):
    """θ(s) = sin(2πs) + 0.3 s over a time-warped phase s, θ̇ by finite differences."""
    demos = []
    for _ in range(n):
        steps = int(rng.integers(80, 121))
        s = np.linspace(0, 1, steps) ** rng.uniform(0.85, 1.15)
        theta = np.sin(2 * np.pi * s) + 0.3 * s + rng.normal(scale=0.003, size=steps)
        demos.append(np.column_stack([theta, np.gradient(theta, dt)]))
    return demos


@pytest.fixture(scope="module")
def skill_model():
    rng = np.random.default_rng(0)
    train = demonstrations(rng, 12)
    model = GMMHMM(20, 1, topology="bakis", max_jump=1, n_iter=50, random_state=0).fit(train)
    return model, demonstrations(rng, 3)


# "input" weights see only θ̇ when estimating θ̂, so on time-warped demonstrations
# (slower than any training one) its filter lags; "thesis" (N(θ)) and "joint" see θ.
@pytest.mark.parametrize("weights,pos_tol", [("input", 0.20), ("joint", 0.05), ("thesis", 0.05)])
def test_reproduces_demonstrated_trajectory(skill_model, weights, pos_tol):
    model, tests = skill_model
    ours = HMMGMR(model, [0], [1], weights=weights, start_prior="model")
    # Baseline: plain GMR over the same states (no temporal information).
    plain = gmr.GMM(
        model.n_components,
        priors=model.start_occupancy(),
        means=model.means_[:, 0],
        covariances=model.covars_[:, 0],
    )
    for demo in tests:
        theta_hat, theta_dot_hat = ours.predict_sequence(demo[:, 0], demo[:, 1])
        rmse_pos = np.sqrt(np.mean((theta_hat[:, 0] - demo[:, 0]) ** 2))
        rmse_vel = np.sqrt(np.mean((theta_dot_hat[:, 0] - demo[:, 1]) ** 2))
        rmse_plain = np.sqrt(
            np.mean((plain.predict(np.array([1]), demo[:, 1:])[:, 0] - demo[:, 0]) ** 2)
        )
        print(
            f"HMM-GMR ({weights}) RMSE: theta {rmse_pos:.4f} (range {np.ptp(demo[:, 0]):.2f}, plain GMR "
            f"{rmse_plain:.4f}), theta_dot {rmse_vel:.4f} (range {np.ptp(demo[:, 1]):.2f})"
        )
        assert rmse_pos < pos_tol * np.ptp(demo[:, 0])
        assert (
            rmse_pos < 0.5 * rmse_plain
        )  # the forward variable resolves where θ̇ alone is ambiguous
        assert rmse_vel < 0.10 * np.ptp(demo[:, 1])


# (column of the density's input, row of the weights): "input" weights θ̂ by N(θ̇) and
# θ̂̇ by N(θ); "thesis" (eq. 20 as printed) both by one forward variable on N(θ).
@pytest.mark.parametrize("weights,rows", [("input", ((1, 0), (0, 1))), ("thesis", ((0, 0),))])
def test_weights_are_the_normalised_forward_variable(skill_model, weights, rows):
    model, tests = skill_model
    demo = tests[0]
    ours = HMMGMR(model, [0], [1], weights=weights, start_prior="model")
    mu, cov = model.means_[:, 0], model.covars_[:, 0]
    for col, row in rows:
        log_b = np.column_stack(
            [
                multivariate_normal(mu[i, col], cov[i, col, col]).logpdf(demo[:, col])
                for i in range(model.n_components)
            ]
        )
        emis, _ = fb.scaled_emissions(log_b[None])
        alpha, _ = fb.forward_scaled(model.startprob_, model.transmat_, emis)
        ours.reset("s")
        for t in range(len(demo)):
            ours.step("s", demo[t, :1], demo[t, 1:])
            np.testing.assert_allclose(
                ours.weights_of("s")[row], alpha[0, t], rtol=1e-7, atol=1e-12
            )


def test_rejects_mixtures_and_overlapping_dims(skill_model):
    model, _ = skill_model
    with pytest.raises(ValueError, match="disjoint"):
        HMMGMR(model, [0], [0])
    mix = GMMHMM(2, 2)
    mix.weights_ = np.full((2, 2), 0.5)
    with pytest.raises(ValueError, match="n_mix=1"):
        HMMGMR(mix, [0], [1])


def test_far_sample_keeps_exact_weights_and_unreachable_sample_restarts(skill_model):
    """Bakis: after sitting in state 0, a sample next to the last state underflows every
    reachable density (exact log-space filter); one unreachable in every way restarts."""
    model, _ = skill_model
    gmr_model = HMMGMR(model, [0], [1], weights="joint", start_prior="model")
    mu, cov = model.means_[:, 0], model.covars_[:, 0]
    first = mu[0]
    gmr_model.step("s", first[:1], first[1:])
    far = mu[-1] + np.array([0.0, 40.0])  # many σ from everything, nearest the last states
    theta_hat, theta_dot_hat = gmr_model.step("s", far[:1], far[1:])
    assert np.all(np.isfinite(theta_hat)) and np.all(np.isfinite(theta_dot_hat))
    log_b = np.array(
        [multivariate_normal(mu[i], cov[i]).logpdf(far) for i in range(model.n_components)]
    )
    log_b0 = np.array(
        [multivariate_normal(mu[i], cov[i]).logpdf(first) for i in range(model.n_components)]
    )
    with np.errstate(divide="ignore"):
        la0 = np.log(model.startprob_) + log_b0
        h0 = np.exp(la0 - np.logaddexp.reduce(la0))
        pred = h0 @ model.transmat_
        la = np.log(pred) + log_b
    want = np.exp(la - np.logaddexp.reduce(la))
    np.testing.assert_allclose(gmr_model.weights_of("s")[0], want, rtol=1e-6, atol=1e-12)


def test_setpoint_error_of_each_weighting_on_held_out_demonstrations():
    """Synthetic steering manoeuvres (time-warped, lbg_net.models.synthetic): a 25-state
    Bakis HMM on 12 demonstrations, set-points on 6 held-out ones, default start prior.
    Measured (docs/models.md): RMSE θ̂ thesis 0.019, joint 0.023, input 0.087 (θ range
    0.93); θ̂̇ 0.30, 0.19, 0.30 (θ̇ range 5.0). Every weighting follows the demonstration;
    thesis and input share their θ̂̇ (both weight it by the forward variable on N(θ))."""
    from lbg_net.models.synthetic import steering_demos

    model = GMMHMM(25, 1, topology="bakis", n_iter=50, random_state=0).fit(steering_demos(12, seed=0))
    held = steering_demos(6, seed=1)
    theta, theta_dot = (np.concatenate([d[:, i] for d in held]) for i in (0, 1))
    rmse = {}
    for weights in ("thesis", "joint", "input"):
        g = HMMGMR(model, [0], [1], weights=weights)
        out = [g.predict_sequence(d[:, 0], d[:, 1]) for d in held]
        pos = np.concatenate([o[0][:, 0] for o in out])
        vel = np.concatenate([o[1][:, 0] for o in out])
        rmse[weights] = (np.sqrt(np.mean((pos - theta) ** 2)), np.sqrt(np.mean((vel - theta_dot) ** 2)))
        print(f"{weights:6s} RMSE theta {rmse[weights][0]:.4f} (range {np.ptp(theta):.2f}), "
              f"theta_dot {rmse[weights][1]:.4f} (range {np.ptp(theta_dot):.2f})")
    for weights, (pos_err, vel_err) in rmse.items():
        assert pos_err < (0.1 if weights == "input" else 0.04) * np.ptp(theta)
        assert vel_err < 0.1 * np.ptp(theta_dot)
    assert rmse["thesis"][1] == pytest.approx(rmse["input"][1], rel=1e-12)
    assert rmse["thesis"][0] != pytest.approx(rmse["joint"][0], rel=1e-3)
