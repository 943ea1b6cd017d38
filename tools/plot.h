#pragma once
/// A small scatter-plot PNG writer for the benchmarks (no plotting library on the machine):
/// axes with ticks and labels in a built-in 3x5 pixel font, one colour per group with a
/// legend, and a polyline through the points marked as the Pareto front.
#include <string>
#include <vector>

namespace brickray::cli {

struct PlotPoint {
    double x = 0, y = 0;
    int group = 0;
    bool front = false;  ///< on the Pareto front (connected by a line)
};

/// Writes a width x height PNG; x is drawn on a log10 scale when logX.
void writeScatterPlot(const std::string& path, const std::vector<PlotPoint>& points,
                      const std::vector<std::string>& groups, const std::string& title,
                      const std::string& xLabel, const std::string& yLabel, bool logX,
                      int width = 900, int height = 560);

}  // namespace brickray::cli
