"""The reference experiment of Morin et al.: the numbers every default is taken from.

One home for them (docs/design.md, section "The reference experiment"): a signature's
default, a synthetic movie, a command-line default and a test all import them from here,
so changing the set-up is a one-line change. Defaults are for convenience only: every
function takes its own value, and the analysis lists each default it assumed.
"""

#: Roller radius a, um (diameter 4.8 um).
ROLLER_RADIUS_UM = 2.4
#: Roller diameter 2a, um.
ROLLER_DIAMETER_UM = 2 * ROLLER_RADIUS_UM
#: Post (hard-core) radius b, um.
POST_RADIUS_UM = 10.0
#: Interaction range l ~ 2b, um.
INTERACTION_RANGE_UM = 2 * POST_RADIUS_UM
#: Roller speed v0, um/s (225-250 measured).
SPEED_UM_S = 240.0
#: Orientational (rotational) diffusivity D without posts, 1/s.
ROTATIONAL_DIFFUSIVITY_1_S = 1.5
#: Camera frame rate, frames per second.
FPS = 188.0
#: Camera calibration, um per pixel (a 2048 x 2048 camera over the 2.4 mm field).
PIXEL_SIZE_UM = 1.15
