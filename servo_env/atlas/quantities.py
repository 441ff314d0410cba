"""The zone's quantities from its two margins: one definition for every scorer.

For a tuning of the new configuration at a condition (thesis chapter 7):

* ``A = G - G_c``: the gain advantage, its steady-state gain over the conventional
  configuration's (dB);
* ``B = P_c - P``: the peak margin, how far its resonance peak stays below the
  conventional one's (dB);
* ``M = min(A, B)``: the zone margin, ``>= 0`` inside the operating zone.

The atlas's query, the env's reward lookup, the atlas's check against the direct
computation and the agents' planners and differentiable objectives all build the
reward's ``q`` (``servo_env.envs.reward``) here.  It sits in the atlas layer, the
lowest one the env may import that knows the zone (``analysis`` is forbidden to it).
"""

from __future__ import annotations

from servo_env.common.arrays import ArrayOrTensor, namespace


def zone_quantities(
    gain_advantage: ArrayOrTensor, peak_margin: ArrayOrTensor
) -> dict[str, ArrayOrTensor]:
    """The reward's ``q``: ``{"gain_advantage": A, "peak_margin": B, "margin": min(A, B)}``.

    Parameters
    ----------
    gain_advantage : numpy array or torch tensor
        ``A = G - G_c`` (dB), kept as given (not copied).
    peak_margin : numpy array or torch tensor
        ``B = P_c - P`` (dB), of the same kind, broadcastable with ``A``.

    Returns
    -------
    dict
        ``A``, ``B`` and the elementwise ``M = min(A, B)`` (``numpy.minimum`` or
        ``torch.minimum``: a torch ``M`` keeps the gradient of the smaller one).
    """
    xp = namespace(gain_advantage)
    return {
        "gain_advantage": gain_advantage,
        "peak_margin": peak_margin,
        "margin": xp.minimum(gain_advantage, peak_margin),
    }
