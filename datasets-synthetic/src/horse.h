// The horse-gallop scene (private to the module; scene.cc dispatches to it, the tests read
// it). See horse.cc for the gait numbers and their sources.
#pragma once

#include "muybridge/synth/synth.h"

namespace muybridge::synth {

// travel = false: the scene MakeScene("horse-gallop") returns, galloping in place as on a
// treadmill (the root's forward travel removed, the ground under the stance hooves moving
// backwards at the gallop speed) so that the ring rig keeps it framed. travel = true: the
// same motion with the root advancing along +z at the mean speed, stance hooves still.
Scene MakeHorseGallopScene(bool travel);

}  // namespace muybridge::synth
