"""Hypothesis strategies shared by the reader fuzz tests."""

from hypothesis import strategies as st

#: Any JSON-like value, NaN and huge numbers included.
json_values = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.text(max_size=5),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4),
    max_leaves=20,
)


def mutated(document, json_values=json_values):
    """A strategy: ``document`` (a dict) with one key path replaced by an arbitrary value."""

    def paths(value, prefix=()):
        yield prefix
        if isinstance(value, dict):
            for k, v in value.items():
                yield from paths(v, prefix + (k,))
        elif isinstance(value, list):
            for i, v in enumerate(value[:3]):
                yield from paths(v, prefix + (i,))

    all_paths = [p for p in paths(document) if p]

    def replace(path, new):
        import copy

        out = copy.deepcopy(document)
        target = out
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = new
        return out

    return st.builds(replace, st.sampled_from(all_paths), json_values)
