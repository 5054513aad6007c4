"""The simulated material benchmark goes through the EpisodeWriter into a valid, labelled dataset."""
from __future__ import annotations

import numpy as np

from miccheck_data.validate import validate_path
from miccheck_data.views import AudioWindows
from recorders.sim.materials import INTERACTIONS, MATERIALS, write_materials_dataset


def test_materials_dataset_is_valid_labelled_and_seeded(tmp_path):
    ds = write_materials_dataset(tmp_path / "a", seed=3, takes_per_class=4, duration_s=2.0, workers=1, progress=False)
    assert len(ds) == 4 * len(MATERIALS)
    assert validate_path(ds.root) == []
    counts = ds.summary()["labels"]
    assert counts["object"] == {m: 4 for m in MATERIALS}
    assert counts["interaction"] == {i: len(MATERIALS) for i in INTERACTIONS}
    ep = ds.filter(object="glass_cup")[0]
    assert ep.audio().sample_rate == 48_000 and ep.audio().n_samples == 96_000
    assert ep.events("contact_on") and not ds.filter(object="blank")[0].events("contact_on")
    view = AudioWindows(ds)
    assert view.classes[-1] == "blank" and set(view.classes) == set(MATERIALS)
    again = write_materials_dataset(tmp_path / "b", seed=3, takes_per_class=4, duration_s=2.0, workers=2, progress=False)
    for e1, e2 in zip(ds, again):
        np.testing.assert_array_equal(e1.audio().read(), e2.audio().read())
