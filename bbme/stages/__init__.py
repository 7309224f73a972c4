"""The detector's host stages: what runs after the device's per-block search, in code every backend shares.

The device returns exact integer maps (motion, cost, runner-up cost,
horizontal and vertical texture); these stages turn them into obstacles, identically whichever
backend computed the maps:

``confidence``
    which blocks' motion can be trusted (texture, uniqueness, a minimum inside the search range);
``change``
    while the camera stands still, the blocks whose match costs far more than the still background's;
    while it moves (where the preset asks), those found moving with the background whose match costs far
    more per unit of texture than the background's;
``egomotion``
    the background's motion field, fitted robustly to the confident blocks;
``moving``
    the blocks whose motion departs from the background's, in either direction;
``regions``
    obstacle boxes from the moving blocks;
``tracking``
    obstacles followed from frame to frame, confirmed, with their time to contact;
``hysteresis``
    a steering decision that changes only when the new one holds.

``docs/ALGORITHM.md`` specifies each one.
"""
