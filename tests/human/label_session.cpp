// A small real run of Algorithm 1 (PEBBLE-style reward updates on the point mass, 2 sessions of
// 3 queries) with a person as the teacher, for the end-to-end tests:
//
//   human_label_session web <run dir> [token]   serves the page on 127.0.0.1 (any free port,
//        written to <run dir>/port), then lingers (up to 60 s) after the run until <run dir>/quit
//   human_label_session terminal <run dir>      reads keys from standard input
//
// The trainer's own labels.log in the run folder shows which answers reached it, in order;
// <run dir>/result.txt holds the run's counts when it is over.
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <string>
#include <thread>

#include <metapref/env.hpp>
#include <metapref/meta.hpp>
#include <metapref/query.hpp>
#include <metapref/teacher.hpp>
#include <metapref/trainer.hpp>
#include <metapref/teacher/terminal.hpp>
#include <metapref/teacher/web.hpp>

using namespace metapref;

namespace {

using Net = nn::Mlp<float, nn::LeakyReLU, nn::Tanh>;
using Model = RewardModel<Net>;
using Pebble = ContinualAdam<Model>;

template <class TeacherType>
RunSummary runWith(TeacherType teacher, const std::filesystem::path& dir,
                   const std::function<void(const RunProgress&)>& progress = {}) {
  AnyEnvironment env = makeEnvironment("point_mass");
  env.setTask({-0.75, 0.8});
  rl::Sac<float>::Options sac;
  sac.hidden = {32, 32};
  sac.batchSize = 32;
  PreferenceRLOptions o;
  o.totalSteps = 520;
  o.warmupSteps = 100;
  o.sessionEvery = 150;
  o.perSession = 3;
  o.budget = 6;
  o.segmentLength = 10;
  o.evalEvery = 100;
  o.evalEpisodes = 1;
  o.checkpointEvery = 0;
  o.seed = 3;
  Rng init(7);
  PreferenceRL<AnyEnvironment, Pebble, query::UniformSampler, TeacherType> trainer(
      env, sac, Pebble::fromRandom(Model(Net({6, 16, 16, 1}), 2), init, {.maxEpochs = 10}),
      query::QuerySchedule<query::UniformSampler>{}, std::move(teacher), o, dir);
  if (progress) trainer.onProgress(progress);
  return trainer.run();
}

void writeResult(const std::filesystem::path& dir, const RunSummary& s) {
  writeFileAtomically(dir / "result.txt", "sessions " + std::to_string(s.sessions) + "\nasked " +
                                              std::to_string(s.queriesAsked) + "\nlabelled " +
                                              std::to_string(s.queriesLabelled) + "\nskipped " +
                                              std::to_string(s.queriesSkipped) + "\n");
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::cerr << "usage: " << argv[0] << " web|terminal <run dir> [token]\n";
    return 2;
  }
  const std::string mode = argv[1];
  const std::filesystem::path dir = argv[2];
  std::filesystem::create_directories(dir);
  AnyEnvironment drawEnv = makeEnvironment("point_mass");
  try {
    if (mode == "web") {
      WebTeacherOptions o;
      o.port = 0;
      o.token = argc > 3 ? argv[3] : "";
      o.logPath = dir / "human_labels.jsonl";
      o.metricsCsv = dir / "metrics.csv";
      o.budget = 6;
      o.target = taskTarget(drawEnv);  // the page draws it (browser_e2e.js checks)
      WebTeacher web(sceneFunction(drawEnv), o);
      writeFileAtomically(dir / "port", std::to_string(web.port()));
      std::cerr << "serving " << web.url() << "\n";
      const RunSummary s = runWith(web, dir);
      web.finish();
      writeResult(dir, s);
      for (int i = 0; i < 600 && !std::filesystem::exists(dir / "quit"); ++i)
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      return 0;
    }
    if (mode == "terminal") {
      TerminalTeacherOptions o;
      o.logPath = dir / "human_labels.jsonl";
      o.budget = 6;
      const RunSummary s = runWith(TerminalTeacher(sceneFunction(drawEnv), std::cout, o), dir);
      writeResult(dir, s);
      std::cout << "RUN FINISHED: " << s.queriesAsked << " asked, " << s.queriesLabelled << " labelled\n" << std::flush;
      return 0;
    }
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 1;
  }
  std::cerr << "unknown teacher `" << mode << "`\n";
  return 2;
}
