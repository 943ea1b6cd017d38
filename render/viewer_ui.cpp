// The viewer's HUD (frame time, residency, memory, streaming rate) and panel (mode, TF preset
// and editor over the histogram, LOD bias, step, clip plane, volume visibility).
#include "render/viewer_ui.h"

#include <imgui.h>

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace brickray {

void Viewer::buildUi(const ViewerFrame& last) {
    Ui& ui = *mUi;
    RenderSettings& b = mScene.base;
    // HUD.
    ImGui::SetNextWindowPos(ImVec2(8, 8), ImGuiCond_Once);
    ImGui::SetNextWindowBgAlpha(0.55f);
    ImGui::Begin("HUD", nullptr,
                 ImGuiWindowFlags_AlwaysAutoResize | ImGuiWindowFlags_NoFocusOnAppearing);
    ImGui::Text("frame %llu  %.1f ms (GPU %.1f ms)%s", (unsigned long long)last.frame,
                mLastFrameTime, last.gpuMs,
                last.moving      ? "  moving: coarse"
                : last.converged ? "  complete"
                                 : "  refining");
    std::string lv;
    for (size_t l = 0; l < last.residentPerLevel.size(); ++l)
        lv += fmt::format("{}L{}:{}", l ? " " : "", l, last.residentPerLevel[l]);
    ImGui::Text("resident %llu bricks  %s", (unsigned long long)last.resident, lv.c_str());
    ImGui::Text("requests %u  uploads %u  loads pending %llu", last.requests, last.uploads,
                (unsigned long long)last.loadsPending);
    ImGui::Text("host %.1f / %.0f MB   GPU %.1f / %.0f MB", last.hostBytes / 1048576.0,
                mPagerOptions.hostBudgetBytes / 1048576.0, last.gpuBytes / 1048576.0,
                mPagerOptions.gpuBudgetBytes / 1048576.0);
    ImGui::Text("streamed %.2f MB/s", mStreamRate / 1048576.0);
    if (registering()) ImGui::Text("registering ... (the window stays live)");
    if (mOpts.layout != ViewerLayout::ThreeD)
        ImGui::Text("crosshair %.1f, %.1f, %.1f mm", mCrosshair[0], mCrosshair[1], mCrosshair[2]);
    if (!mRegistrations.empty()) {
        const nlohmann::json& r = mRegistrations.back();
        ImGui::Text("registered %s: %s %.4f (%.1f s)", r["moving"].get<std::string>().c_str(),
                    r["metric_name"].get<std::string>().c_str(), r["metric"].get<double>(),
                    r["seconds"].get<double>());
    }
    ImGui::End();

    // Panel.
    ImGui::SetNextWindowPos(ImVec2(8, 130), ImGuiCond_Once);
    ImGui::SetNextWindowBgAlpha(0.7f);
    ImGui::Begin("Scene", nullptr, ImGuiWindowFlags_AlwaysAutoResize);
    FusionSettings before = mScene;
    if (ImGui::BeginCombo("mode", modeName(b.mode))) {
        for (Mode m : allModes())
            if (ImGui::Selectable(modeName(m), m == b.mode)) b.mode = m;
        ImGui::EndCombo();
    }
    float bias = float(b.camera.lodBias), step = float(b.camera.stepVoxels);
    if (ImGui::SliderFloat("LOD bias", &bias, 0.f, 8.f)) b.camera.lodBias = bias;
    if (ImGui::SliderFloat("step (voxels)", &step, 0.1f, 4.f)) b.camera.stepVoxels = step;
    ImGui::Checkbox("shade", &b.shade);
    if (FusionRenderer::lightable(mScene) && lightingApplies(b.mode)) {
        // Shadows and occlusion light single-volume DVR and iso.
        ImGui::SameLine();
        ImGui::Checkbox("shadows", &b.shadows);
        ImGui::SameLine();
        ImGui::Checkbox("ao", &b.ao);
    }
    {
        int layout = int(mOpts.layout);
        if (ImGui::Combo("layout", &layout, "3d\0slices\0quad\0"))
            mOpts.layout = ViewerLayout(layout);
        if (mOpts.layout != ViewerLayout::ThreeD) {
            ImGui::SameLine();
            ImGui::Checkbox("planes", &mOpts.showPlanes);
        }
    }
    if (!mOpts.series.empty()) {  // a series: the slider scrubs, . and , step
        int t = mTime;
        if (ImGui::SliderInt("time", &t, 0, int(mOpts.series.size()) - 1)) setTime(t);
    }
    // Clip plane.
    ImGui::Checkbox("clip", &ui.clipOn);
    ImGui::SameLine();
    ImGui::Combo("axis", &ui.clipAxis, "x\0y\0z\0");
    ImGui::SameLine();
    ImGui::Checkbox("flip", &ui.clipFlip);
    auto [lo, hi] = worldBounds(mScene.layers[0].store->meta());
    ImGui::SliderFloat("offset (mm)", &ui.clipOffset, float(lo[size_t(ui.clipAxis)]),
                       float(hi[size_t(ui.clipAxis)]));
    applyClip();
    // Volumes.
    for (size_t i = 0; i < mScene.layers.size(); ++i) {
        FusionLayer& l = mScene.layers[i];
        ImGui::Checkbox(fmt::format("{} ({})", l.name, layerRoleName(l.role)).c_str(), &l.visible);
        if (l.role == LayerRole::Intensity) {
            ImGui::SameLine();
            if (ImGui::RadioButton(fmt::format("edit##{}", i).c_str(), ui.selected == int(i)))
                ui.selected = int(i);
        }
    }
    // Transfer function of the selected volume: preset, and points over the histogram.
    FusionLayer& sel =
        mScene.layers[size_t(std::clamp(ui.selected, 0, int(mScene.layers.size()) - 1))];
    if (sel.role == LayerRole::Intensity) {
        const StoreMeta& m = sel.store->meta();
        if (!sel.tf) {
            const FusionRenderer::Plan p = FusionRenderer::plan(mScene);
            const size_t i = size_t(&sel - mScene.layers.data());
            if (p.resolved.size() > i && !p.resolved[i].tf.points.empty())
                sel.tf = p.resolved[i].tf;
            else
                sel.tf = loadTransferFunction("mri", m);
        }
        if (ImGui::BeginCombo("TF preset", sel.tf->name.c_str())) {
            for (const auto& name : transferFunctionPresets())
                if (ImGui::Selectable(name.c_str())) sel.tf = loadTransferFunction(name, m);
            ImGui::EndCombo();
        }
        const auto& counts = m.histogram.counts;
        if (!counts.empty()) {
            std::vector<float> h(counts.size()), a(counts.size());
            float top = 0;
            for (size_t i = 1; i < counts.size(); ++i)
                top = std::max(top, std::log1p(float(counts[i])));
            for (size_t i = 0; i < counts.size(); ++i) {
                h[i] = std::log1p(float(counts[i])) / std::max(top, 1.f);
                const double v = m.histogram.lo + (m.histogram.hi - m.histogram.lo) * (i + 0.5) /
                                                      double(counts.size());
                a[i] = float(sel.tf->eval(v)[3]);
            }
            ImGui::PlotHistogram("histogram", h.data(), int(h.size()), 0, nullptr, 0.f, 1.f,
                                 ImVec2(260, 60));
            ImGui::PlotLines("TF alpha", a.data(), int(a.size()), 0, nullptr, 0.f, 1.f,
                             ImVec2(260, 40));
        }
        auto& pts = sel.tf->points;
        // A colour map's many points fold into one node (open it to edit them one by one).
        const bool many = pts.size() > 16;
        const bool listed = !many || ImGui::TreeNode("points", "%zu points", pts.size());
        for (size_t i = 0; listed && i < pts.size(); ++i) {
            ImGui::PushID(int(i));
            float v = float(pts[i].value);
            float c[4] = {float(pts[i].r), float(pts[i].g), float(pts[i].b), float(pts[i].a)};
            ImGui::SetNextItemWidth(90);
            if (ImGui::DragFloat("##v", &v, float((m.valueMax - m.valueMin) / 500 + 1e-6)))
                pts[i].value = v;
            ImGui::SameLine();
            if (ImGui::ColorEdit4("##c", c, ImGuiColorEditFlags_NoInputs))
                pts[i] = {pts[i].value, c[0], c[1], c[2], c[3]};
            ImGui::SameLine();
            if (pts.size() > 1 && ImGui::SmallButton("x")) {
                pts.erase(pts.begin() + long(i));
                ImGui::PopID();
                break;
            }
            ImGui::PopID();
        }
        if (listed && ImGui::SmallButton("add point")) {
            TfPoint p = pts.back();
            p.value += (m.valueMax - m.valueMin) * 0.05;
            pts.push_back(p);
        }
        if (many && listed) ImGui::TreePop();
        std::sort(pts.begin(), pts.end(),
                  [](const TfPoint& x, const TfPoint& y) { return x.value < y.value; });
        if (mScene.layers.size() == 1) b.tf = sel.tf;
    }
    if (!ui.error.empty()) ImGui::TextColored(ImVec4(1, 0.4f, 0.3f, 1), "%s", ui.error.c_str());
    ImGui::Text("drag: orbit  right drag: pan  wheel: zoom  WASD/QE: fly  R: reset  Esc: quit");
    ImGui::Text("M: mode  T: TF preset  +/-: LOD bias  [/]: step  C: clip  1-9: volumes  H: UI");
    ImGui::Text(
        "V: layout  P: planes  slices: click/drag crosshair, wheel pages, right drag "
        "window");
    ImGui::Text("J/L K/I U/O: nudge (Shift: rotate)  G: register  ./,: time");
    ImGui::End();
    // A change the renderer refuses (e.g. a mode fused volumes cannot intermix) is undone.
    try {
        (void)FusionRenderer::plan(mScene);
        ui.error.clear();
    } catch (const UsageError& e) {
        ui.error = e.what();
        mScene = before;
    }
}

}  // namespace brickray
