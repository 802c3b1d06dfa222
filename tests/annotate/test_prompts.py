import numpy as np
import pytest

from annotate.synth.objects import make_object
from annotate.synth.prompts import TEMPLATES, make_prompts, noun_phrases
from model.errors import InputError


def test_colour_twins_are_told_apart_by_colour():
    rng = np.random.default_rng(0)
    objs = [make_object("mug", rng, colour="red"), make_object("mug", rng, colour="blue"), make_object("apple", rng, colour="green")]
    phrases = noun_phrases(objs, rng)
    assert phrases[0].endswith("red mug") and phrases[1].endswith("blue mug")
    prompts = make_prompts(objs, rng)
    assert len(set(prompts)) == 3
    for prompt, obj in zip(prompts, objs):
        assert prompt.endswith(f"{obj.colour} {obj.category}")
        assert any(prompt.startswith(t.split("{}")[0]) for t in TEMPLATES)


def test_size_twins_get_size_words():
    rng = np.random.default_rng(1)
    objs = [make_object("box", rng, colour="green", size=0.05), make_object("box", rng, colour="green", size=0.95)]
    assert noun_phrases(objs, rng) == ["small green box", "large green box"]


def test_indistinguishable_objects_are_refused():
    rng = np.random.default_rng(2)
    objs = [make_object("ball", rng, colour="red", size=0.5), make_object("ball", np.random.default_rng(2), colour="red", size=0.5)]
    with pytest.raises(InputError):
        noun_phrases(objs, rng)
