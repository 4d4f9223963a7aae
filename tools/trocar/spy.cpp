#include "spy.hpp"

#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <ostream>

#include "trocar/launch/process.hpp"
#include "trocar/error.hpp"
#include "trocar/service/lcm_node.hpp"

namespace trocar {
namespace {

namespace fs = std::filesystem;

constexpr const char* kTypesJarName = "trocar_lcmtypes.jar";

//! First existing regular file of `candidates`, "" when none.
std::string first_file(const std::vector<std::string>& candidates) {
  for (const std::string& path : candidates) {
    std::error_code ec;
    if (!path.empty() && fs::is_regular_file(path, ec)) return fs::absolute(path).lexically_normal().string();
  }
  return {};
}

std::string listed(const std::vector<std::string>& paths) {
  std::string out;
  for (const std::string& p : paths) {
    if (!out.empty()) out += ", ";
    out += p;
  }
  return out.empty() ? "(nowhere)" : out;
}

}  // namespace

SpySearchPaths default_spy_search_paths(const std::string& exe_dir, const std::string& source_dir) {
  SpySearchPaths search;
  if (!exe_dir.empty()) {
    search.types_jars.push_back((fs::path(exe_dir).parent_path() / "share" / "java" / kTypesJarName).string());
  }
  if (!source_dir.empty()) {
    search.types_jars.push_back((fs::path(source_dir) / "build" / "share" / "java" / kTypesJarName).string());
  }
  search.lcm_jars = {"/usr/share/java/lcm.jar", "/usr/local/share/java/lcm.jar"};
  search.chart_jars = {"/usr/share/java/jchart2d.jar", "/usr/local/share/java/jchart2d.jar"};
  return search;
}

SpyCommand spy_command(const SpyOptions& options, const SpySearchPaths& search) {
  std::vector<std::string> missing;
  bool need_packages = false;  // a Debian package is missing, not just a build product

  const std::string java = launch::find_on_path(search.java.empty() ? "java" : search.java);
  if (java.empty()) {
    need_packages = true;
    missing.push_back("java: not found on $PATH; install a Java runtime with its GUI toolkit (Debian: default-jre)");
  } else {
    // lcm-spy is a Swing window: a headless runtime (default-jre-headless alone) has no X toolkit.
    std::error_code ec;
    const fs::path real = fs::canonical(java, ec);
    const fs::path toolkit = real.parent_path().parent_path() / "lib" / "libawt_xawt.so";
    if (!ec && !fs::exists(toolkit, ec)) {
      need_packages = true;
      missing.push_back("java GUI toolkit: " + toolkit.string() + " not found (" + real.string() +
                        " is a headless runtime); install default-jre");
    }
  }
  const std::string lcm_jar = first_file(search.lcm_jars);
  if (lcm_jar.empty()) {
    need_packages = true;
    missing.push_back("lcm.jar: not in " + listed(search.lcm_jars) + "; install liblcm-java");
  }
  const std::string chart_jar = first_file(search.chart_jars);
  if (chart_jar.empty()) {
    need_packages = true;
    missing.push_back("jchart2d.jar: not in " + listed(search.chart_jars) + "; install libjchart2d-java");
  }
  std::string types_jar;
  if (!options.types_jar.empty()) {
    types_jar = first_file({options.types_jar});
    if (types_jar.empty()) missing.push_back("--types-jar " + options.types_jar + ": no such file");
  } else {
    types_jar = first_file(search.types_jars);
    if (types_jar.empty()) {
      missing.push_back(std::string(kTypesJarName) + " (trocar's message types): not in " +
                        listed(search.types_jars) +
                        "; build it with `cmake --build build --target trocar_lcmtypes_java` (needs a JDK, "
                        "default-jdk-headless) or pass --types-jar");
    }
  }
  if (!missing.empty()) {
    std::string text = "spy: cannot start lcm-spy, missing " + std::to_string(missing.size()) + " part(s):";
    for (const std::string& m : missing) text += "\n  - " + m;
    if (need_packages) text += "\n(scripts/setup.sh installs the packages)";
    throw Error(text);
  }

  SpyCommand command;
  command.url = service::resolve_lcm_url(options.lcm_url).url;
  command.types_jar = types_jar;
  command.classpath = types_jar + ":" + lcm_jar + ":" + chart_jar;
  if (const char* extra = std::getenv("CLASSPATH"); extra != nullptr && *extra != '\0') {
    command.classpath += ':';
    command.classpath += extra;
  }
  command.argv = {java, "-cp", command.classpath, "lcm.spy.Spy", "--lcm-url=" + command.url};
  return command;
}

std::string shell_command(const std::vector<std::string>& argv) {
  std::string out;
  for (const std::string& arg : argv) {
    if (!out.empty()) out += ' ';
    const bool plain = !arg.empty() && arg.find_first_not_of(
                                           "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789"
                                           "_-./:=,+@%") == std::string::npos;
    if (plain) {
      out += arg;
      continue;
    }
    out += '\'';
    for (char c : arg) {
      if (c == '\'') {
        out += "'\\''";
      } else {
        out += c;
      }
    }
    out += '\'';
  }
  return out;
}

int run_spy(const SpyOptions& options, std::ostream& out) {
  const SpyCommand command = spy_command(options, default_spy_search_paths(launch::executable_dir(), TROCAR_SOURCE_DIR));
  if (options.print_command) {
    out << shell_command(command.argv) << "\n";
    return 0;
  }
  const char* display = std::getenv("DISPLAY");
  if (display == nullptr || *display == '\0') {
    throw Error("spy: $DISPLAY is not set: lcm-spy opens a window; run it in a desktop session, over `ssh -X`, or "
                "under Xvfb (`xvfb-run trocar spy`); `trocar spy --print-command` shows the command");
  }
  out << "trocar spy: lcm-spy on " << command.url << ", types from " << command.types_jar << "\n"
      << "  " << shell_command(command.argv) << "\n";
  out.flush();

  // lcm-spy scans $CLASSPATH as well as -cp: left set, every plugin and type in it would be
  // found twice. Its entries are already on -cp.
  ::unsetenv("CLASSPATH");
  std::vector<char*> argv;
  for (const std::string& arg : command.argv) argv.push_back(const_cast<char*>(arg.c_str()));
  argv.push_back(nullptr);
  execv(argv[0], argv.data());
  throw Error("spy: cannot run " + command.argv[0] + ": " + std::strerror(errno));
}

}  // namespace trocar
