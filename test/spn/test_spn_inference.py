"""Exact inference against brute-force enumeration: normalisation, marginals, MPE, conditionals, sampling."""

from __future__ import annotations

import math

import pytest
import torch
from spn_reference import (
    Reference,
    all_states,
    brute_marginals,
    evidence_weights,
    joint_table,
    mixed_evidence,
    random_spn,
)

from topo_spn.spn import SPNConfig, evidence_from_states, unknown_evidence
from topo_spn.spn import model as model_module

SMALL = {
    "3x3 to singletons": SPNConfig(3, 3, num_decompositions=2, num_sums=2, num_input_mixtures=2, seed=1),
    "4x2 to singletons": SPNConfig(4, 2, num_decompositions=2, num_sums=2, num_input_mixtures=2, seed=2),
    "5x2 depth 1 factorised": SPNConfig(5, 2, depth=1, num_decompositions=3, num_sums=3, num_input_mixtures=2, seed=3),
    "1 variable": SPNConfig(1, 4, num_input_mixtures=3, seed=5),
    "4x4 depth 0": SPNConfig(4, 4, depth=0, num_input_mixtures=3, seed=6),
}
LARGER = {
    "5x3 ternary splits": SPNConfig(
        5, 3, depth=2, num_decompositions=2, num_subsets=3, num_sums=2, num_input_mixtures=3, seed=4
    ),
    "5x4 depth 2": SPNConfig(5, 4, depth=2, num_decompositions=3, num_sums=3, num_input_mixtures=3, seed=7),
}
ALL = {**SMALL, **LARGER}


@pytest.mark.parametrize("name", list(ALL))
def test_distribution_sums_to_one_and_matches_reference(name: str) -> None:
    spn = random_spn(ALL[name])
    states, joint = joint_table(spn)
    assert float(joint.sum()) == pytest.approx(1.0, abs=1e-12)
    unknown = unknown_evidence(1, spn.num_vars, spn.num_states, torch.float64)
    assert float(spn.log_likelihood(unknown).detach()) == pytest.approx(0.0, abs=1e-12)
    reference = Reference(spn)
    lam = mixed_evidence(6, spn.config)
    expected = torch.tensor([math.log(reference.root_value(row)) for row in lam], dtype=torch.float64)
    torch.testing.assert_close(spn.log_likelihood(lam).detach(), expected, rtol=0, atol=1e-10)
    for row in states[:: max(1, len(states) // 7)]:
        one_hot = torch.nn.functional.one_hot(row, spn.num_states).double()
        assert float(joint[(states == row).all(1)]) == pytest.approx(reference.root_value(one_hot), rel=1e-10)


@pytest.mark.parametrize("name", list(ALL))
def test_float32_matches_float64(name: str) -> None:
    spn64 = random_spn(ALL[name])
    spn32 = random_spn(ALL[name]).float()
    lam = mixed_evidence(20, spn64.config)
    torch.testing.assert_close(spn32.log_likelihood(lam.float()).double(), spn64.log_likelihood(lam), rtol=0, atol=2e-5)
    torch.testing.assert_close(spn32.marginals(lam.float()).double(), brute_marginals(spn64, lam), rtol=0, atol=1e-5)


@pytest.mark.parametrize("name", list(ALL))
def test_marginals_match_enumeration(name: str) -> None:
    spn = random_spn(ALL[name])
    lam = mixed_evidence(30, spn.config)
    marginals = spn.marginals(lam)
    assert not marginals.requires_grad
    torch.testing.assert_close(marginals, brute_marginals(spn, lam), rtol=0, atol=1e-10)
    torch.testing.assert_close(marginals.sum(-1), torch.ones(lam.shape[:2], dtype=torch.float64), rtol=0, atol=1e-10)
    observed = (lam == 1).sum(-1) == 1  # one-hot rows
    observed &= (lam.sum(-1) == 1)
    assert torch.equal(marginals[observed] > 0.5, lam[observed] > 0.5)


@pytest.mark.parametrize("name", list(ALL))
def test_written_out_backward_pass_equals_autograd_in_one_pass_or_in_chunks(name: str, monkeypatch) -> None:
    """``log_likelihood_and_grad`` runs its own top-down derivative pass, in chunks of
    ``rows_per_pass`` rows: the gradient of autograd through the upward pass, either way."""
    spn = random_spn(ALL[name])
    lam = mixed_evidence(600, spn.config)
    leaf = lam.clone().requires_grad_(True)
    expected_value = spn.log_likelihood(leaf)
    (expected,) = torch.autograd.grad(expected_value.sum(), leaf)
    for pass_bytes in (model_module.PASS_BYTES, 1):  # 1 byte: chunks of the minimum, 256 rows
        monkeypatch.setattr(model_module, "PASS_BYTES", pass_bytes)
        value, grad = spn.log_likelihood_and_grad(lam)
        torch.testing.assert_close(value, expected_value.detach(), rtol=0, atol=1e-12)
        torch.testing.assert_close(grad, expected, rtol=1e-10, atol=1e-12)
    assert spn.rows_per_pass == 256


def test_marginals_work_inside_inference_mode() -> None:
    spn = random_spn(SMALL["4x2 to singletons"])
    lam = mixed_evidence(5, spn.config)
    with torch.inference_mode():
        inside = spn.marginals(lam.clone())
    torch.testing.assert_close(inside, spn.marginals(lam))


@pytest.mark.parametrize(
    ("name", "sharpness"), [(name, 4.0) for name in SMALL] + [("4x2 to singletons", 0.0)]  # 0: uniform, all ties
)
def test_mpe_is_the_exhaustive_argmax_over_states_and_induced_trees(name: str, sharpness: float) -> None:
    spn = random_spn(SMALL[name], sharpness=sharpness)
    reference = Reference(spn)
    lam = mixed_evidence(8, spn.config, seed=1)
    result = spn.mpe(lam)
    for row, assignment, log_value in zip(lam, result.assignment, result.log_value):
        best = reference.exhaustive_mpe(row)
        assert float(log_value) == pytest.approx(math.log(best), abs=1e-10)
        attained = reference.root_value(row * torch.nn.functional.one_hot(assignment, spn.num_states), maximise=True)
        assert math.log(attained) == pytest.approx(math.log(best), abs=1e-10)


@pytest.mark.parametrize("name", list(LARGER))
def test_mpe_matches_enumeration_of_states_with_max_over_hidden_sums(name: str) -> None:
    spn = random_spn(LARGER[name])
    reference = Reference(spn)
    states = all_states(spn.num_vars, spn.num_states)
    rows = mixed_evidence(3, spn.config, seed=2)
    for row in rows[: 3 if spn.num_states ** spn.num_vars < 500 else 2]:  # the reference is slow
        one_hot = torch.nn.functional.one_hot(states, spn.num_states)
        values = [reference.root_value(row * x, maximise=True) for x in one_hot]
        result = spn.mpe(row[None])
        assert float(result.log_value[0]) == pytest.approx(math.log(max(values)), abs=1e-10)
        attained = reference.root_value(row * torch.nn.functional.one_hot(result.assignment[0], spn.num_states), True)
        assert attained == pytest.approx(max(values), rel=1e-10)


def test_mpe_keeps_observed_states_and_returns_longs() -> None:
    config = LARGER["5x4 depth 2"]
    spn = random_spn(config, torch.float32)
    states = torch.randint(0, config.num_states, (50, config.num_vars), generator=torch.Generator().manual_seed(3))
    observed = states.clone()
    observed[:, ::2] = -1
    result = spn.mpe(evidence_from_states(observed, config.num_states))
    assert result.assignment.dtype == torch.long and result.assignment.shape == (50, config.num_vars)
    assert torch.equal(result.assignment[:, 1::2], states[:, 1::2])
    assert result.log_value.shape == (50,) and bool((result.log_value <= 0).all())


@pytest.mark.parametrize("name", ["4x2 to singletons", "5x2 depth 1 factorised"])
def test_conditional_log_prob_matches_enumeration(name: str) -> None:
    spn = random_spn(SMALL[name])
    states, joint = joint_table(spn)
    evidence = mixed_evidence(10, spn.config, seed=4)
    query_states = torch.randint(0, spn.num_states, (10, spn.num_vars), generator=torch.Generator().manual_seed(5))
    query_states[:, 1:] = -1
    query = evidence_from_states(query_states, spn.num_states, torch.float64)
    both = (evidence_weights(states, query * evidence) * joint).sum(1)
    expected = both.log() - (evidence_weights(states, evidence) * joint).sum(1).log()
    torch.testing.assert_close(spn.conditional_log_prob(query, evidence), expected, rtol=0, atol=1e-10)


def test_conditional_log_prob_of_contradicted_query_is_minus_inf() -> None:
    spn = random_spn(SMALL["4x2 to singletons"])
    evidence = evidence_from_states(torch.tensor([[0, -1, -1, -1]]), 2, torch.float64)
    query = evidence_from_states(torch.tensor([[1, -1, -1, -1]]), 2, torch.float64)
    assert float(spn.conditional_log_prob(query, evidence).detach()) == float("-inf")


def test_samples_follow_the_distribution() -> None:
    spn = random_spn(SMALL["4x2 to singletons"], torch.float32, sharpness=2.0)
    states, joint = joint_table(spn.double())
    spn = spn.float()
    samples = spn.sample(20_000, torch.Generator().manual_seed(0))
    codes = samples @ (2 ** torch.arange(3, -1, -1))
    empirical = torch.bincount(codes, minlength=16).double() / len(samples)
    # the total variation of 20k samples over 16 cells is about 0.01
    assert float((empirical - joint).abs().sum() / 2) < 0.03
    assert torch.equal(samples, spn.sample(20_000, torch.Generator().manual_seed(0)))


def test_conditional_samples_follow_the_posterior() -> None:
    spn = random_spn(SMALL["3x3 to singletons"], sharpness=2.0)
    states, joint = joint_table(spn)
    evidence = torch.ones(1, 3, 3, dtype=torch.float64)
    evidence[0, 0] = torch.tensor([0.0, 1.0, 0.0])  # observed
    evidence[0, 1] = torch.tensor([0.2, 1.0, 3.0])  # soft
    samples = spn.sample_conditional(evidence.expand(20_000, 3, 3), torch.Generator().manual_seed(1))
    assert bool((samples[:, 0] == 1).all())
    posterior = evidence_weights(states, evidence)[0] * joint
    posterior /= posterior.sum()
    codes = samples @ torch.tensor([9, 3, 1])
    empirical = torch.bincount(codes, minlength=27).double() / len(samples)
    assert float((empirical - posterior).abs().sum() / 2) < 0.03


def test_weight_sharing_gives_instance_marginals_by_autograd() -> None:
    """The template method's pattern: one SPN on many variable tuples of a bigger model,
    S(lam) = 1/K sum_k prod_{g in P_k} S_T(lam_g); marginals by back-propagating to lam."""
    template = random_spn(SPNConfig(2, 3, num_sums=2, num_input_mixtures=2, seed=8))
    partitions = torch.tensor([[[0, 1], [2, 3]], [[1, 2], [3, 0]], [[2, 0], [1, 3]]])  # [K, groups, 2]
    instance_states = all_states(4, 3)
    generator = torch.Generator().manual_seed(9)
    lam = torch.rand(4, 3, generator=generator, dtype=torch.float64) * (torch.rand(4, 3, generator=generator) > 0.3)
    lam[lam.sum(-1) == 0] = 1.0
    lam[2] = torch.tensor([0.0, 0.0, 1.0])

    lam = lam.requires_grad_(True)
    occurrences = lam[partitions.flatten(0, 1)]  # [K * groups, 2, 3]: one batch for all occurrences
    per_partition = template.log_likelihood(occurrences).view(3, 2).sum(1)
    log_s = torch.logsumexp(per_partition, 0) - math.log(3)
    (grad,) = torch.autograd.grad(log_s, lam)
    marginals = lam.detach() * grad

    _, pair_joint = joint_table(template)
    pair = pair_joint.view(3, 3)
    weights = evidence_weights(instance_states, lam.detach()[None])[0]
    joint = sum(
        math.prod(pair[instance_states[:, a], instance_states[:, b]] for a, b in partition) for partition in partitions
    ) / 3
    posterior = weights * joint
    expected = torch.stack(
        [torch.stack([posterior[instance_states[:, v] == s].sum() for s in range(3)]) for v in range(4)]
    ) / posterior.sum()
    torch.testing.assert_close(marginals, expected, rtol=0, atol=1e-10)
    assert float(log_s.detach().exp()) == pytest.approx(float(posterior.sum()), rel=1e-10)


def test_parameters_receive_gradients_and_padding_stays_finite() -> None:
    spn = random_spn(LARGER["5x3 ternary splits"], torch.float32)
    lam = mixed_evidence(16, spn.config, torch.float32)
    spn.log_likelihood(lam).sum().backward()
    for logits in spn.logits():
        assert logits.grad is not None and bool(torch.isfinite(logits.grad).all())


def test_empty_batches() -> None:
    spn = random_spn(SMALL["4x2 to singletons"], torch.float32)
    lam = torch.ones(0, 4, 2)
    assert spn.log_likelihood(lam).shape == (0,)
    assert spn.marginals(lam).shape == (0, 4, 2)
    assert spn.mpe(lam).assignment.shape == (0, 4)
    assert spn.sample(0).shape == (0, 4)


@pytest.mark.parametrize(
    ("lam", "error", "match"),
    [
        (torch.ones(2, 4, 3), ValueError, "shape"),
        (torch.ones(2, 4), ValueError, "shape"),
        (torch.ones(2, 4, 2, dtype=torch.float64), TypeError, "dtype"),
        (-torch.ones(2, 4, 2), ValueError, "non-negative"),
        (torch.full((2, 4, 2), float("nan")), ValueError, "finite"),
        (torch.zeros(2, 4, 2), ValueError, "impossible"),
    ],
)
def test_invalid_evidence_is_rejected(lam: torch.Tensor, error: type[Exception], match: str) -> None:
    spn = random_spn(SMALL["4x2 to singletons"], torch.float32)
    for query in (spn.log_likelihood, spn.marginals, spn.mpe, spn.sample_conditional):
        with pytest.raises(error, match=match):
            query(lam)


def test_evidence_from_states_validates() -> None:
    lam = evidence_from_states(torch.tensor([[0, -1, 2]]), 3)
    torch.testing.assert_close(lam, torch.tensor([[[1.0, 0, 0], [1, 1, 1], [0, 0, 1]]]))
    with pytest.raises(ValueError, match="lie in"):
        evidence_from_states(torch.tensor([[3]]), 3)
    with pytest.raises(TypeError, match="integer"):
        evidence_from_states(torch.tensor([[0.0]]), 3)
