#pragma once

// `trocar log plot` and `trocar log reanalyze`: figures from a recording with gnuplot.

#include <iosfwd>
#include <string>
#include <vector>

namespace trocar {

//! What plot_log() draws and where.
struct LogPlotOptions {
  std::string log;              //!< lcm-logger file
  std::string out_dir;          //!< figures, data files and index.html go here (created)
  std::string arm;              //!< arm YAML for the joint limits; empty = from the scenario or lab_arm.yaml
  std::string summary;          //!< summary.json to show; empty = summary.json beside the log, if any
  std::string gnuplot = "gnuplot";  //!< gnuplot executable
};

//! What plot_log() wrote.
struct LogPlotResult {
  std::vector<std::string> figures;  //!< PNG and SVG files
  std::string index_html;            //!< the page showing them
  int steps = 0;                     //!< scenario steps found
  int64_t damage_count = 0;          //!< damaged regions skipped in the log
};

//! Streams the log once into data files, runs gnuplot on a generated script, writes index.html.
//! @throw trocar::Error when the log cannot be read, the arm not loaded or gnuplot fails.
LogPlotResult plot_log(const LogPlotOptions& options, std::ostream& out);

//! What reanalyze_log() recomputes.
struct ReanalyzeOptions {
  std::string log;      //!< lcm-logger file
  std::string arm;      //!< arm YAML with the link dimensions to use
  std::string ring;     //!< "cx,cy,cz,radius[,tube_radius[,ax,ay,az]]" [m], empty = the recorded incision
  std::string out_dir;  //!< reanalysis.csv and the figures (created)
  std::string gnuplot = "gnuplot";  //!< gnuplot executable
};

//! Recomputes clearance and RCM error from every recorded joint state with `arm` (and `ring`),
//! writes them beside the recorded values in reanalysis.csv and plots both.
//! @throw trocar::Error on a bad arm, ring, log or gnuplot failure.
int reanalyze_log(const ReanalyzeOptions& options, std::ostream& out);

//! Default arm for a recording: config/scenarios/<scenario>.yaml's arm when that file exists
//! below `source_dir`, else config/arms/lab_arm.yaml.
std::string default_arm_for(const std::string& scenario_name, const std::string& source_dir);

}  // namespace trocar

namespace trocar::detail {

//! Runs `gnuplot script` in `dir`, output into dir/gnuplot.log.
//! @throw trocar::Error naming the script and the log's tail when gnuplot cannot run or fails.
void run_gnuplot(const std::string& gnuplot, const std::string& script, const std::string& dir);

//! A gnuplot command pair writing `name`.png and `name`.svg with `plot` (a complete set of commands).
std::string png_and_svg(const std::string& name, const std::string& commands, int width = 1000, int height = 600);

}  // namespace trocar::detail
