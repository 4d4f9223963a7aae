#pragma once

// `trocar spy`: lcm-spy with trocar's message types. Debian's /usr/bin/lcm-spy (LCM 1.3.1) passes
// -Xincgc, which Java 17 refuses, so this runs `java -cp <types jar>:lcm.jar:jchart2d.jar
// lcm.spy.Spy --lcm-url=URL` itself, with the types jar found beside the build it belongs to.

#include <iosfwd>
#include <string>
#include <vector>

namespace trocar {

//! What `trocar spy` shows and where it looks for its parts.
struct SpyOptions {
  std::string lcm_url;           //!< empty = $LCM_DEFAULT_URL or the default (this host only)
  std::string types_jar;         //!< trocar_lcmtypes.jar; empty = search (see spy_command)
  bool print_command = false;    //!< print the java command line and exit instead of running it
};

//! Where `trocar spy` looks for its files; every list is searched in order.
struct SpySearchPaths {
  std::vector<std::string> types_jars;  //!< candidate trocar_lcmtypes.jar paths
  std::vector<std::string> lcm_jars;    //!< candidate lcm.jar paths (package liblcm-java)
  std::vector<std::string> chart_jars;  //!< candidate jchart2d.jar paths (package libjchart2d-java)
  std::string java;                     //!< java executable, empty = `java` on $PATH
};

//! The default search: the types jar at `<exe_dir>/../share/java/` (build/bin/trocar ->
//! build/share/java) then `<source_dir>/build/share/java/`; lcm.jar and jchart2d.jar in
//! /usr/share/java then /usr/local/share/java.
SpySearchPaths default_spy_search_paths(const std::string& exe_dir, const std::string& source_dir);

//! The resolved command: argv (argv[0] = java) and the class path it carries.
struct SpyCommand {
  std::vector<std::string> argv;  //!< java -cp CLASSPATH lcm.spy.Spy --lcm-url=URL
  std::string classpath;          //!< types jar, lcm.jar, jchart2d.jar, then $CLASSPATH if set
  std::string url;                //!< the resolved LCM URL
  std::string types_jar;          //!< the types jar used
};

//! Resolves java and the three jars. $CLASSPATH, when set, is appended to the class path (extra
//! types or lcm-spy plugins stay visible, as with Debian's launcher).
//! @throw trocar::Error naming every missing part (java, its GUI toolkit, lcm.jar, jchart2d.jar,
//! the types jar), where it was looked for and what to install or build.
SpyCommand spy_command(const SpyOptions& options, const SpySearchPaths& search);

//! Shell-quoted command line for humans and scripts.
std::string shell_command(const std::vector<std::string>& argv);

//! Runs `trocar spy`: prints what it starts, then replaces this process with java (so Ctrl-C and
//! signals reach lcm-spy directly). Returns only with print_command (0).
//! @throw trocar::Error when a part is missing, $DISPLAY is not set, or exec fails.
int run_spy(const SpyOptions& options, std::ostream& out);

}  // namespace trocar
