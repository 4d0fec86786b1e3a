// SPDX-License-Identifier: BSD-3-Clause
// The rise command: subcommands bal, bench, generate-bal, spheres, posegraph,
// and sfm from the module rise-sfm.so (sfm_module.h).
#include <dlfcn.h>
#include <malloc.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <system_error>
#include <vector>

#include <Eigen/Core>

#include "commands.h"
#include "sfm_module.h"

namespace {

// The first command-line word at or after `from` that is not an option (0: none).
int NextWord(int argc, char** argv, int from) {
  for (int i = from; i < argc; ++i) {
    if (argv[i][0] != '-') return i;
  }
  return 0;
}

bool HasSubcommand(CLI::App* app, const std::string& name) {
  for (const CLI::App* s : app->get_subcommands([](CLI::App*) { return true; })) {
    if (s->get_name() == name) return true;
  }
  return false;
}

// The module is loaded when the command line names sfm or bench sfm, or no
// command rise has without it (--help, --version, or a typo, whose message
// lists every command); never for bal, posegraph and the rest.
bool NeedsSfmModule(CLI::App* app, CLI::App* bench, int argc, char** argv) {
  const int first = NextWord(argc, argv, 1);
  if (first == 0 || !HasSubcommand(app, argv[first])) return true;
  if (std::string(argv[first]) != "bench") return false;
  const int second = NextWord(argc, argv, first + 1);
  return second == 0 || !HasSubcommand(bench, argv[second]);
}

// Beside the executable (the build tree), then where install() puts it.
std::vector<std::filesystem::path> ModuleCandidates() {
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec) return {};
  const std::filesystem::path dir = exe.parent_path();
  return {dir / "rise-sfm.so", (dir / RISE_SFM_MODULE_RELATIVE_DIR / "rise-sfm.so").lexically_normal()};
}

// Loads rise-sfm.so and registers its commands; returns OpenCV's version, or
// registers stand-ins that say why the commands are missing and returns "".
std::string LoadSfmModule(CLI::App* app, CLI::App* bench, int* exit_code) {
  std::string why = "rise-sfm.so not found beside the rise executable or in its install directory";
  for (const std::filesystem::path& path : ModuleCandidates()) {
    std::error_code ec;
    if (!std::filesystem::exists(path, ec)) continue;
    void* module = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);  // never closed: its callbacks run at parse.
    if (module == nullptr) {
      const char* e = dlerror();
      why = "cannot load " + path.string() + ": " + (e != nullptr ? e : "unknown error");
      break;
    }
    auto entry = reinterpret_cast<rise::app::RegisterSfmModuleFn>(dlsym(module, rise::app::kRegisterSfmModuleSymbol));
    const rise::app::SfmModuleAbi abi{RISE_VERSION, sizeof(CLI::App)};
    const char* opencv = entry != nullptr ? entry(&abi, app, bench, exit_code) : nullptr;
    if (opencv != nullptr) return opencv;
    why = path.string() + " is not the module of this rise build (" + RISE_VERSION + ")";
    break;
  }
  for (auto [parent, name] : {std::pair<CLI::App*, const char*>{app, "sfm"}, {bench, "bench sfm"}}) {
    CLI::App* cmd = parent->add_subcommand("sfm", "(unavailable: " + why + ")");
    cmd->allow_extras();
    cmd->prefix_command();
    cmd->callback([exit_code, why, name = std::string(name)] {
      rise::app::PrintError(name, "the sfm commands are unavailable: " + why);
      *exit_code = 1;
    });
  }
  return "";
}

}  // namespace

int main(int argc, char** argv) {
  // An incremental update allocates and frees tangent-sized vectors (0.5 MB
  // at 60k variables); glibc returns such blocks to the kernel each time and
  // page-faults them back in, measured at ~8% of an online BA run on this
  // kind of VM. Keep them in the heap (32 MB is glibc's largest threshold).
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  CLI::App app{"rise: robust incremental least squares (RISE, Rosen/Kaess/Leonard ICRA 2012) for bundle adjustment"};
  app.require_subcommand(1);
  int exit_code = 0;
  rise::app::RegisterBal(&app, &exit_code);
  rise::app::RegisterBench(&app, &exit_code);
  rise::app::RegisterGenerateBal(&app, &exit_code);
  rise::app::RegisterSpheres(&app, &exit_code);
  rise::app::RegisterPoseGraph(&app, &exit_code);
  CLI::App* bench = app.get_subcommand("bench");
  std::string opencv = "not loaded";
  if (NeedsSfmModule(&app, bench, argc, argv)) {
    opencv = LoadSfmModule(&app, bench, &exit_code);
    if (opencv.empty()) opencv = "unavailable";
  }
  // What a bug report needs: rise's version and the libraries' it was built with.
  app.set_version_flag("--version", std::string("rise ") + RISE_VERSION + " (Eigen " +
                                        std::to_string(EIGEN_WORLD_VERSION) + "." +
                                        std::to_string(EIGEN_MAJOR_VERSION) + "." +
                                        std::to_string(EIGEN_MINOR_VERSION) + ", OpenCV " + opencv + ")");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;  // Usage errors exit 2 (STYLE.md, Errors).
  }
  return exit_code;
}
