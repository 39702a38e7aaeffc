"""Diffusion Policy (Chi et al. 2023): a 1-D temporal conv UNet with FiLM conditioning on the
observation window, trained to predict DDPM noise on action sequences (``diffusers`` schedulers),
with an exponential moving average of the weights owned here (:mod:`.ema`).

``diffusers`` takes seconds to import, so :mod:`.policy` loads only when a diffusion model is built."""
