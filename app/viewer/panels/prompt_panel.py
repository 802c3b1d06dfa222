"""The Prompt panel: the prompt, the sampler and guidance settings, and the Detect / Cancel controls.

Its widgets are the one source of a detection's settings (:meth:`PromptPanel.settings`); every
default comes from :mod:`model.defaults` and the checkpoint (its guidance form and scales).
Enter in the prompt box detects; changing guidance, its form or scales, raw or compare re-runs
the shown prompt with the same seed, so the effect is seen alone. Picking a form sets its scales
to that form's defaults (a ``w`` means something else in each form).
"""

from __future__ import annotations

import viser

from app.viewer.result import DetectSettings
from app.viewer.session import ViewerSession
from model.defaults import DEFAULT_N, DEFAULT_SAMPLER, DEFAULT_STEPS, MAX_GRASPS_SHOWN, MAX_SEED, MAX_STEPS, MAX_W
from model.sampling.detector import Progress
from model.sampling.guidance import FORMS, GuidanceForm, guidance_form
from model.sampling.plan import resolve_form



class PromptPanel:
    """Prompt and guidance controls for one session."""

    def __init__(self, session: ViewerSession) -> None:
        self.session = session
        self._building = True
        gui = session.gui
        with gui.add_folder("Prompt"):
            self.prompt = gui.add_text("Prompt", initial_value="", hint="any text; Enter or Detect runs it")
            self.detect_button = gui.add_button("Detect", color="green", icon=viser.Icon.PLAYER_PLAY)
            self.cancel_button = gui.add_button("Cancel", disabled=True)
            self.progress = gui.add_progress_bar(0.0, visible=False)
            self.n_slider = gui.add_slider("Grasps", min=1, max=MAX_GRASPS_SHOWN, step=1, initial_value=DEFAULT_N)
            self.sampler = gui.add_dropdown("Sampler", ["ddim", "ddpm"], initial_value=DEFAULT_SAMPLER)
            self.steps = gui.add_slider("DDIM steps", min=1, max=MAX_STEPS, step=1, initial_value=DEFAULT_STEPS)
            self.seed = gui.add_number("Seed", initial_value=0, min=0, max=MAX_SEED, step=1)
            detector = session.detector
            self.npg = gui.add_checkbox("Negative guidance", initial_value=detector.default_npg if detector else True,
                                        hint="the checkpoint's default is what measured better on held-out data")
            form = detector.default_form if detector else guidance_form()
            self.form = gui.add_dropdown("Guidance form", FORMS, initial_value=form.name,
                                         hint="how the prompt-free, prompted and negative branches combine (model/sampling/guidance.py)")
            self.w = gui.add_slider("w", min=0.0, max=MAX_W, step=0.05, initial_value=form.w)
            self.w_neg = gui.add_slider("w_neg", min=0.0, max=MAX_W, step=0.05, initial_value=form.w_neg or 0.0,
                                        visible=form.w_neg is not None, hint="negative strength (composable, perp)")
            self.raw = gui.add_checkbox("Raw samples", initial_value=False,
                                        hint="the diffusion samples as drawn: no checks, repair or ranking (research comparisons)")
            self.compare = gui.add_checkbox("Compare with / without NPG", initial_value=False)
            self.negatives = gui.add_text("Avoid (comma-separated)", initial_value="", hint="named negative prompts")
            self.negative_mode = gui.add_dropdown("Negative", ["learned", "user", "both"], initial_value="learned")
        self._building = False

        self.prompt.on_update(lambda _: self._on_prompt_edited())
        self.detect_button.on_click(lambda _: self.detect())
        self.cancel_button.on_click(lambda _: session.cancel())
        self.sampler.on_update(lambda _: self._on_sampler())
        self.form.on_update(lambda _: self._on_form())
        for handle in (self.npg, self.w, self.w_neg, self.compare, self.raw):
            handle.on_update(lambda _: self._resample())
        session.subscribe("prompt", self._asked)
        session.subscribe("detect", lambda _: self.detect())
        session.subscribe("job", self._job_changed)
        session.subscribe("progress", self._progressed)

    def settings(self) -> DetectSettings:
        """The current widget values as one snapshot."""
        negatives = tuple(p.strip() for p in self.negatives.value.split(",") if p.strip())
        return DetectSettings(
            prompt=self.prompt.value.strip(),
            n=int(self.n_slider.value),
            sampler=self.sampler.value,
            steps=None if self.sampler.value == "ddpm" else int(self.steps.value),
            seed=int(self.seed.value),
            raw=bool(self.raw.value),
            npg=bool(self.npg.value),
            form_name=self.form.value,
            w=float(self.w.value),
            w_neg=float(self.w_neg.value) if self.w_neg.visible else None,
            compare=bool(self.compare.value),
            negatives=negatives if self.negative_mode.value != "learned" and self.npg.value else (),
            negative_mode=self.negative_mode.value,
        )

    def detect(self) -> bool:
        """Detect with the current settings (cancelling the detection in flight)."""
        return self.session.detect(self.settings())

    def _asked(self, prompt: str) -> None:
        self.prompt.value = prompt  # fires _on_prompt_edited, which detects

    def _on_prompt_edited(self) -> None:
        if not self._building and self.prompt.value.strip():
            self.detect()  # each new value (Enter) starts a detection; it cancels the one still running

    def _on_sampler(self) -> None:
        ddpm = self.sampler.value == "ddpm"
        self.steps.disabled = ddpm
        self.steps.label = "DDPM steps (all T)" if ddpm else "DDIM steps"

    def _form_defaults(self, name: str) -> GuidanceForm:
        detector = self.session.detector
        return resolve_form(detector.traits, name) if detector is not None else guidance_form(name)

    def _on_form(self) -> None:
        form = self._form_defaults(self.form.value)
        self._building = True  # one re-run for the whole change, not one per slider
        self.w.value = form.w
        self.w_neg.visible = form.w_neg is not None
        if form.w_neg is not None:
            self.w_neg.value = form.w_neg
        self._building = False
        self._resample()

    def _resample(self) -> None:
        """Guidance, w, raw or compare changed: re-run the last prompt with the same seed, if there was one."""
        if not self._building and self.session.busy_or_shown:
            self.detect()

    def _job_changed(self, running: bool) -> None:
        self.cancel_button.disabled = not running
        if running:
            self.progress.value = 0.0
        self.progress.visible = running

    def _progressed(self, p: Progress) -> None:
        self.progress.value = 100.0 * p.done / max(p.total, 1)
