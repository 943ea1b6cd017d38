#pragma once
/// The viewer's interactive state (panel selections, clip plane, input) shared by its frame loop
/// (viewer.cpp) and its ImGui HUD and panel (viewer_ui.cpp). Private to the viewer.
#include <chrono>
#include <map>
#include <string>
#include <vector>

#include "render/viewer.h"

namespace brickray {

using ViewerClock = std::chrono::steady_clock;

struct Viewer::Ui {
    int selected = 0;  ///< the volume the TF controls edit
    bool clipOn = false, clipFlip = false;
    int clipAxis = 2;
    float clipOffset = 0;
    std::string error;  ///< the last refused change
    bool dragging = false;
    int dragView = -1;         ///< the view a drag started in (ViewLayout::viewAt)
    std::map<int, bool> keys;  ///< last state of the one-shot keys
    double lastX = 0, lastY = 0;
    ViewerClock::time_point lastMove = ViewerClock::now() - std::chrono::seconds(10);
    std::vector<ClipPlane> baseClips;  ///< from the command line
};

}  // namespace brickray
