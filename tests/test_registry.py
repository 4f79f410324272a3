"""The registry of the paper's algorithms: its entries, Table III against the classes, and who reads it."""

import inspect

import pytest

from sb3_tocla import AC, CACLA, FAC, TOCLA, registry
from sb3_tocla.experiments import cli as experiments_cli
from sb3_tocla.experiments import paper
from sb3_tocla.experiments.presets import VARIANTS
from sb3_tocla.stream_ac import StreamAC
from sb3_tocla.tuning import cli as tuning_cli
from sb3_tocla.tuning import paper_genes, sb3_fitness
from sb3_tocla.zoo import ALGORITHMS as ZOO_ALGORITHMS
from sb3_tocla.zoo import layout

SPECS = list(registry.ALGORITHMS.values())


def _parameters(spec: registry.AlgorithmSpec) -> dict[str, inspect.Parameter]:
    return dict(inspect.signature(spec.algorithm_class.__init__).parameters)


def test_the_paper_algorithms_in_its_order():
    assert list(registry.ALGORITHMS) == ["AC", "CACLA", "FAC", "TOCLA"]
    assert [spec.algorithm_class for spec in SPECS] == [AC, CACLA, FAC, TOCLA]
    assert [spec.zoo_name for spec in SPECS] == ["ac", "cacla", "fac", "tocla"]


@pytest.mark.parametrize("spec", SPECS, ids=lambda spec: spec.name)
def test_table_iii_is_the_class_defaults(spec):
    """Table III is written once, in the registry; the classes' defaults must be those very numbers."""
    parameters = _parameters(spec)
    model = spec.algorithm_class(env=None, _init_setup_model=False)  # every argument left at its default
    for gene, (mean, std) in spec.table_iii.items():
        assert parameters[gene].default is None, f"{spec.name}.{gene}: None, the recipe's (here the paper's) value"
        assert spec.algorithm_class._paper_defaults[gene] == mean, f"{spec.name}.{gene}"
        assert getattr(model, gene) == mean, f"{spec.name}.{gene}"
        assert std > 0
    assert spec.paper_values() == {gene: mean for gene, (mean, _) in spec.table_iii.items()}


@pytest.mark.parametrize("spec", SPECS, ids=lambda spec: spec.name)
def test_the_search_space_is_table_iii_genes_and_constructor_arguments(spec):
    parameters = _parameters(spec)
    assert [gene.name for gene in spec.search_space] == list(spec.table_iii)
    for gene in spec.search_space:
        assert gene.name in parameters and gene.low < gene.high and gene.mutation in ("log", "linear")
        assert gene.low <= spec.table_iii[gene.name][0] <= gene.high
    assert set(spec.authors_variant) <= set(parameters)


def test_lambda_is_tuned_for_the_forward_td_lambda_critics_only():
    with_lambda = [spec.name for spec in SPECS if "td_lambda" in [g.name for g in spec.search_space]]
    assert with_lambda == ["FAC", "TOCLA"]
    assert {(g.low, g.high, g.mutation) for s in SPECS for g in s.search_space if g.name != "td_lambda"} == {
        (*registry.LEARNING_RATE_RANGE, "log")
    }


def test_the_registry_is_read_only():
    spec = registry.ALGORITHMS["TOCLA"]
    with pytest.raises(TypeError):
        registry.ALGORITHMS["PPO"] = spec  # type: ignore[index]
    with pytest.raises(TypeError):
        spec.table_iii["td_lambda"] = (0.0, 0.0)  # type: ignore[index]
    with pytest.raises(TypeError):
        spec.authors_variant["gamma"] = 0.9  # type: ignore[index]
    with pytest.raises(AttributeError):
        spec.search_space = ()  # type: ignore[misc]


def test_tuning_experiments_and_zoo_read_the_registry():
    names = list(registry.ALGORITHMS)
    # the experiments
    assert list(paper.ALGORITHMS) == names
    assert {spec.name: dict(spec.table_iii) for spec in SPECS} == paper.TABLE_III
    assert list(paper.TABLE_IV) == list(paper.TABLE_V) == names  # the paper's result tables, one row per algorithm
    assert {variant: list(by_algo) for variant, by_algo in VARIANTS.items()} == {"package": names, "authors": names}
    assert VARIANTS["authors"] == {spec.name: dict(spec.authors_variant) for spec in SPECS}
    learn = experiments_cli.build_parser()._subparsers._group_actions[0].choices["learn"]
    assert next(action.default for action in learn._actions if action.dest == "algos") == names
    # the tuning
    assert [name for name, module in sb3_fitness.ALGORITHMS.items() if module == "sb3_tocla"] == names
    assert set(sb3_fitness.ALGORITHMS) == {*names, *sb3_fitness.SB3_ALGORITHMS}
    for spec in SPECS:
        assert sb3_fitness.SB3Fitness(spec.name, "Pendulum-v1").algorithm_class is spec.algorithm_class
        genes = paper_genes(spec.name, tolerance=1e-3, mutation_probability=0.25)
        assert [(g.name, g.low, g.high, g.mutation) for g in genes] == [
            (g.name, g.low, g.high, g.mutation) for g in spec.search_space
        ]
        assert {(g.tolerance, g.mutation_probability) for g in genes} == {(1e-3, 0.25)}
    algo = next(action for action in tuning_cli.build_parser()._actions if action.dest == "algo")
    assert set(algo.choices) == set(sb3_fitness.ALGORITHMS)
    # the Zoo
    assert {**{spec.zoo_name: spec.algorithm_class for spec in SPECS}, "stream_ac": StreamAC} == ZOO_ALGORITHMS
    assert layout.ALGOS[: len(ZOO_ALGORITHMS)] == tuple(ZOO_ALGORITHMS)
