"""Online learning: Algorithm 3, N2-only and N1-only adaptation (Section V-B, Appendices)."""

from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.online import OnlineLearner
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.se3 import invert
from kdecomp_ros.core.training import (chain_targets, default_rates, fit_offline, learn_sample,
                                       learning_chains)
from kdecomp_ros.experiments.fit_adapt import adapt_experiment
import numpy as np
import pytest


@pytest.fixture(scope='module')
def paper5():
    return load_robot('paper5')


def _curve(result):
    return {int(s): e for s, e in result['curve']}


@pytest.fixture(scope='module')
def tool_runs(paper5):
    runs = {}
    for chains, mode in ((2, 'concurrent'), (2, 'n2_only'), (2, 'n1_only'), (1, 'concurrent')):
        # The paper's learning: a deformation layer (core.deformation_layer) takes the
        # tool in one sample for every model, single network included.
        runs[chains, mode] = adapt_experiment(paper5, 'tool:0.4', mode, 1500, chains=chains,
                                              eval_every=250, seed=0,
                                              online={'deformation_layer': False})
    return runs


def test_offline_models_match_the_paper_setup(tool_runs):
    assert tool_runs[2, 'concurrent']['offline_samples'] == 150
    assert tool_runs[1, 'concurrent']['offline_samples'] == 3125
    assert tool_runs[2, 'concurrent']['split'] == [3, 2]
    # Before adapting, every model is off by the 0.4 m tool.
    for run in tool_runs.values():
        assert 390 < _curve(run)[0] < 410


def test_concurrent_learning_after_tool_falls_with_samples_and_stays_down(tool_runs):
    curve = _curve(tool_runs[2, 'concurrent'])
    assert curve[250] < curve[0] / 4
    # The joint refits have converged by 500 samples or so: later evaluations stay near
    # the lowest one instead of drifting back up.
    later = [curve[k] for k in (500, 750, 1000, 1250, 1500)]
    assert max(later) < 1.5 * min(curve[250], curve[500])
    assert curve[1500] < 10.0


def test_n2_only_beats_concurrent_and_n1_only_cannot(tool_runs):
    # Fig. 8: N2 alone after 500 samples is below both networks after 1500 (Appendix B).
    assert _curve(tool_runs[2, 'n2_only'])[500] < _curve(tool_runs[2, 'concurrent'])[1500]
    assert _curve(tool_runs[2, 'n2_only'])[1500] < 1.0
    # N1 alone cannot express K' = K P (eq. 33): it stays far off.
    assert _curve(tool_runs[2, 'n1_only'])[1500] > 100.0


def test_decomposition_adapts_faster_than_single_network_after_tool(tool_runs):
    assert _curve(tool_runs[2, 'concurrent'])[1500] < _curve(tool_runs[1, 'concurrent'])[1500] / 3


def test_encoder_shift_decomposition_beats_single_network(paper5):
    # Fig. 9: after +10 deg on every encoder.
    paper = {'deformation_layer': False}
    single = adapt_experiment(paper5, 'encoder:10', 'concurrent', 1500, chains=1,
                              eval_every=1500, online=paper)
    double = adapt_experiment(paper5, 'encoder:10', 'concurrent', 1500, chains=2,
                              eval_every=1500, online=paper)
    assert _curve(double)[0] > 50.0
    assert double['mean_mm'] < single['mean_mm'] / 3


def test_appendix_a_converged_networks_differ_from_k1_k2_by_one_constant(paper5):
    deformed = paper5.with_tool([0.4, 0.0, 0.0])
    decomp = make_decomposition('psom', paper5.joint_names, paper5.lower, paper5.upper, 5)
    fit_offline(decomp, SimulatedArm(paper5))
    rng = np.random.default_rng(0)
    q = paper5.random_configurations(3000, rng)
    for qi, Ti in zip(q, deformed.fk(q)):
        learn_sample(decomp, qi, Ti, 'concurrent')
    ref = decomp.reference
    probes = paper5.random_configurations(50, rng)
    zeta = np.tile(ref, (50, 1))
    zeta[:, :3] = probes[:, :3]
    mu = np.tile(ref, (50, 1))
    mu[:, 3:] = probes[:, 3:]
    # eq. 18: N1 = K1 C^-1 and N2 = C K2, with K1, K2 of the deformed robot at the reference.
    C_from_n1 = invert(invert(deformed.fk(zeta)) @ decomp.chain_outputs(zeta)[0])
    K2 = invert(deformed.fk(ref))[None] @ deformed.fk(mu)
    C_from_n2 = decomp.chain_outputs(mu)[1] @ invert(K2)
    C = decomp.chain_outputs(ref[None])[1][0]       # eq. 20: C = N2(ref)
    assert np.linalg.norm(C[:3, 3]) > 0.1           # a real, non-identity constant
    for estimate in (C_from_n1, C_from_n2):
        spread = np.abs(estimate - C).max(axis=0)
        assert spread[:3, 3].max() < 0.03           # metres, against |C t| of ~0.35 m
        assert spread[:3, :3].max() < 0.01


def test_targets_are_computed_before_any_update(paper5):
    decomp = make_decomposition('psom', paper5.joint_names, paper5.lower, paper5.upper, 3)
    fit_offline(decomp, SimulatedArm(paper5))
    q = paper5.random_configurations(1, np.random.default_rng(1))[0]
    T = paper5.with_tool([0.2, 0, 0]).fk(q)
    outputs = [o[0] for o in decomp.chain_outputs(q[None])]
    targets = chain_targets(decomp, q, T)
    assert np.allclose(targets[0] @ outputs[1], T)
    assert np.allclose(outputs[0] @ targets[1], T)
    before = decomp.predict(q[None])[0]
    learn_sample(decomp, q, T, 'concurrent')
    after = decomp.predict(q[None])[0]
    # With 0.5 + 0.5, the composed error at the sample shrinks without changing sign.
    err_before, err_after = T[:3, 3] - before[:3, 3], T[:3, 3] - after[:3, 3]
    assert np.linalg.norm(err_after) < 0.2 * np.linalg.norm(err_before)


def test_modes_and_rates():
    assert learning_chains('concurrent', 3) == [0, 1, 2]
    assert learning_chains('n2_only', 3) == [2]
    assert learning_chains('n1_only', 3) == [0]
    assert learning_chains('frozen', 3) == []
    assert default_rates('concurrent', 2) == [0.5, 0.5]
    assert default_rates('n2_only', 2) == [0.0, 1.0]
    with pytest.raises(ValueError):
        learning_chains('sideways', 2)


@pytest.mark.parametrize('option', ['noise_std', 'noise_orientation_std'])
def test_a_noise_that_is_not_a_positive_number_is_refused(paper5, option):
    decomp = make_decomposition('trig', paper5.joint_names, paper5.lower, paper5.upper, 3)
    for value in (0.0, -1e-3, float('nan')):
        with pytest.raises(ValueError, match=option):
            OnlineLearner(decomp, **{option: value})


def test_frozen_mode_changes_nothing(paper5):
    decomp = make_decomposition('psom', paper5.joint_names, paper5.lower, paper5.upper, 3)
    fit_offline(decomp, SimulatedArm(paper5))
    weights = [c.weights.copy() for c in decomp.chains]
    q = paper5.random_configurations(1, np.random.default_rng(2))[0]
    learn_sample(decomp, q, paper5.with_tool([0.3, 0, 0]).fk(q), 'frozen')
    assert all(np.array_equal(w, c.weights) for w, c in zip(weights, decomp.chains))
