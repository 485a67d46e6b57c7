/**
 * @file meta/trainer.hpp
 * @brief The meta-training loop: outer Adam steps on meta-batches, periodic validation on a
 *        separate task set, keeping the best parameters, and checkpoints.  MIT License.
 *
 * One outer step draws a meta-batch, asks the meta-learner for the mean outer loss and its
 * gradient with respect to the initial parameters theta and the raw inner rates rho, and takes
 * one Adam step on the concatenated vector [theta; rho] (a single nn::Adam, default lr 1e-4, as
 * the authors' single optimiser over weights and rates):
 * \f[ [\theta; \rho] \leftarrow \mathrm{Adam}\big([\theta; \rho],\ [\nabla_\theta L; \nabla_\rho L]\big) \f]
 * Every `evalEvery` steps (and before the first and after the last) the trainer adapts on fixed
 * validation meta-batches drawn once from the validation task set and keeps the parameters and
 * rates with the lowest validation outer loss.
 *
 * Progress goes to optional callbacks, detected at compile time (a missing hook costs nothing;
 * returning true stops training):
 * @code
 * struct Log {
 *   bool onOuterStep(const auto& trainer, std::int64_t step, double outerLoss);
 *   bool onValidation(const auto& trainer, std::int64_t step, const ValidationReport& report);
 *   bool onResumePoint(const auto& trainer, const MetaTrainState<float>& state);
 * };
 * @endcode
 *
 * Resume: onResumePoint() gets, after every outer step (and the validation due at it), the
 * state of the train() call (MetaTrainState: its random stream, the stream it started from,
 * the best parameters so far and the report so far).  Saved with the trainer's checkpoint() of
 * that moment, it lets resumeTraining() continue the call so that it ends bit-identically to
 * the uninterrupted one.
 */
#ifndef METAPREF_META_TRAINER_HPP
#define METAPREF_META_TRAINER_HPP

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <sstream>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/file.hpp"
#include "metapref/core/random.hpp"
#include "metapref/meta/checkpoint.hpp"
#include "metapref/meta/concepts.hpp"
#include "metapref/meta/detail/inner_loop.hpp"
#include "metapref/meta/maml.hpp"
#include "metapref/meta/task_set.hpp"
#include "metapref/meta/types.hpp"
#include "metapref/nn/init.hpp"
#include "metapref/nn/optimizer.hpp"

namespace metapref {

//! One validation result of a training run.
struct ValidationRecord {
  std::int64_t step = 0;     //!< outer steps taken when it was measured
  ValidationReport report;   //!< the metrics
};

//! What MetaTrainer::train() did.
struct MetaTrainReport {
  std::int64_t steps = 0;              //!< outer steps taken in this call
  double lastOuterLoss = 0.0;          //!< the last training meta-batch's outer loss
  std::vector<ValidationRecord> validations;  //!< every validation, in order
  std::int64_t bestStep = -1;          //!< step of the kept parameters (-1: no validation)
  ValidationReport best;               //!< their validation metrics
  bool stoppedByCallback = false;      //!< a callback returned true
  bool diverged = false;               //!< a non-finite outer loss or gradient stopped training
};

/**
 * Where a MetaTrainer::train() call stands after an outer step: with the trainer's checkpoint()
 * of the same moment, what MetaTrainer::resumeTraining() needs to continue it bit-identically.
 * Written and read with save() / load() (inside a file that carries a checksum).
 */
template <class S>
struct MetaTrainState {
  using Vector = Eigen::Matrix<S, Eigen::Dynamic, 1>;
  std::int64_t done = 0;                 //!< outer steps of this call taken
  std::string startRng;                  //!< the stream when the call began (it drew the validation batches)
  std::string rng;                       //!< the stream after `done` steps
  std::uint64_t samplerPosition = 0;     //!< a round-robin training sampler's next task
  double bestLoss = std::numeric_limits<double>::infinity();  //!< the best validation loss so far
  Vector bestTheta, bestRho;             //!< its parameters and raw rates (empty: none yet)
  MetaTrainReport report;                //!< the call's report so far

  void save(BinaryWriter& w) const {
    w.put<std::int64_t>(done);
    w.putString(startRng);
    w.putString(rng);
    w.put<std::uint64_t>(samplerPosition);
    w.put<double>(bestLoss);
    for (const Vector* v : {&bestTheta, &bestRho}) {
      w.put<std::int64_t>(v->size());
      w.putArray(v->data(), static_cast<std::size_t>(v->size()));
    }
    w.put<std::int64_t>(report.steps);
    w.put<double>(report.lastOuterLoss);
    w.put<std::uint64_t>(report.validations.size());
    for (const ValidationRecord& v : report.validations) {
      w.put<std::int64_t>(v.step);
      putReport(w, v.report);
    }
    w.put<std::int64_t>(report.bestStep);
    putReport(w, report.best);
    w.put<std::uint8_t>(report.stoppedByCallback ? 1 : 0);
    w.put<std::uint8_t>(report.diverged ? 1 : 0);
  }
  //! @throws FormatError on a truncated or inconsistent state.
  void load(BinaryReader& r) {
    done = r.get<std::int64_t>();
    startRng = r.getString();
    rng = r.getString();
    samplerPosition = r.get<std::uint64_t>();
    bestLoss = r.get<double>();
    for (Vector* v : {&bestTheta, &bestRho}) {
      const auto n = r.get<std::int64_t>();
      if (n < 0 || static_cast<std::uint64_t>(n) > r.remaining() / sizeof(S))
        detail::fail<FormatError>(r.where(), "length of the best parameters", "<= " + std::to_string(r.remaining() / sizeof(S)), n);
      v->resize(n);
      r.getArray(v->data(), static_cast<std::size_t>(n));
    }
    report.steps = r.get<std::int64_t>();
    report.lastOuterLoss = r.get<double>();
    const auto nv = r.get<std::uint64_t>();
    if (nv > r.remaining() / (sizeof(std::int64_t) + 4 * sizeof(double) + sizeof(std::int32_t)))
      detail::fail<FormatError>(r.where(), "number of validation records", "what the file holds", nv);
    report.validations.resize(static_cast<std::size_t>(nv));
    for (ValidationRecord& v : report.validations) {
      v.step = r.get<std::int64_t>();
      v.report = getReport(r);
    }
    report.bestStep = r.get<std::int64_t>();
    report.best = getReport(r);
    report.stoppedByCallback = r.get<std::uint8_t>() != 0;
    report.diverged = r.get<std::uint8_t>() != 0;
    if (done < 0 || report.steps != done)
      detail::fail<FormatError>(r.where(), "outer steps of the training state", "done = report steps >= 0",
                                std::to_string(done) + " and " + std::to_string(report.steps));
  }

 private:
  static void putReport(BinaryWriter& w, const ValidationReport& v) {
    w.put<double>(v.outerLoss);
    w.put<double>(v.preAdaptSupportAccuracy);
    w.put<double>(v.postAdaptSupportAccuracy);
    w.put<double>(v.postAdaptQueryAccuracy);
    w.put<std::int32_t>(v.tasks);
  }
  static ValidationReport getReport(BinaryReader& r) {
    ValidationReport v;
    v.outerLoss = r.get<double>();
    v.preAdaptSupportAccuracy = r.get<double>();
    v.postAdaptSupportAccuracy = r.get<double>();
    v.postAdaptQueryAccuracy = r.get<double>();
    v.tasks = r.get<std::int32_t>();
    return v;
  }
};

namespace detail {
template <class C, class T>
bool callOuterStep(C& c, const T& trainer, std::int64_t step, double loss) {
  if constexpr (requires { { c.onOuterStep(trainer, step, loss) } -> std::convertible_to<bool>; })
    return static_cast<bool>(c.onOuterStep(trainer, step, loss));
  else if constexpr (requires { c.onOuterStep(trainer, step, loss); }) {
    c.onOuterStep(trainer, step, loss);
    return false;
  } else
    return false;
}
template <class C, class T>
bool callValidation(C& c, const T& trainer, std::int64_t step, const ValidationReport& r) {
  if constexpr (requires { { c.onValidation(trainer, step, r) } -> std::convertible_to<bool>; })
    return static_cast<bool>(c.onValidation(trainer, step, r));
  else if constexpr (requires { c.onValidation(trainer, step, r); }) {
    c.onValidation(trainer, step, r);
    return false;
  } else
    return false;
}
template <class C, class T, class St>
inline constexpr bool hasResumePoint = requires(C& c, const T& t, const St& st) { c.onResumePoint(t, st); };
template <class C, class T, class St>
bool callResumePoint(C& c, const T& trainer, const St& state) {
  if constexpr (requires { { c.onResumePoint(trainer, state) } -> std::convertible_to<bool>; })
    return static_cast<bool>(c.onResumePoint(trainer, state));
  else if constexpr (requires { c.onResumePoint(trainer, state); }) {
    c.onResumePoint(trainer, state);
    return false;
  } else
    return false;
}
inline std::string rngText(const Rng& rng) {
  std::ostringstream os;
  os << rng;
  return os.str();
}
inline void rngFromText(std::string_view where, const std::string& text, Rng& rng) {
  std::istringstream is(text);
  Rng r;
  is >> r;
  if (!is) fail<FormatError>(where, "random stream of the training state", "a generator state", "unreadable text");
  rng = r;
}
}  // namespace detail

/**
 * Meta-trains a reward model's initial parameters and inner rates.
 * @tparam ModelType a RewardModel<Net, Likelihood>.
 * @tparam LearnerType Maml<SecondOrder, PerTensorLr> (default), Maml<FirstOrder, ...>, Reptile<...>.
 */
template <class ModelType, class LearnerType = Maml<>>
class MetaTrainer {
  static_assert(MetaLearner<LearnerType, ModelType>,
                "metapref::MetaTrainer: LearnerType must model metapref::MetaLearner: name(), innerSteps(), "
                "innerLr(), metaGradient() (see meta/concepts.hpp)");

 public:
  using Model = ModelType;
  using Learner = LearnerType;
  using InnerLr = typename Learner::InnerLr;
  using Scalar = typename Model::Scalar;
  using Vector = typename Model::Vector;
  using Batch = TaskBatch<Scalar>;
  using SamplerOptions = typename MetaBatchSampler<Scalar>::Options;
  using OuterOptions = typename nn::Adam<Scalar>::Options;

  struct Options {
    std::int64_t outerSteps = 1000;  //!< outer steps per train() call
    int evalEvery = 100;             //!< validate every N steps (0: only before and after)
    int validationBatches = 10;      //!< validation meta-batches (drawn once per train())
    SamplerOptions batches{};        //!< T = 4 tasks, 32 support / 32 query comparisons
    OuterOptions outer{.learningRate = 1e-4};  //!< the outer Adam
    int threads = 1;                 //!< task-parallel threads
    bool keepBest = true;            //!< end train() with the best validated parameters
    void validate() const {
      constexpr std::string_view where = "metapref::MetaTrainer::Options::validate()";
      if (outerSteps < 0) detail::fail(where, "outerSteps", ">= 0", outerSteps);
      if (evalEvery < 0) detail::fail(where, "evalEvery", ">= 0", evalEvery);
      if (validationBatches < 1) detail::fail(where, "validationBatches", ">= 1", validationBatches);
      if (threads < 1) detail::fail(where, "threads", ">= 1", threads);
      batches.validate();
      outer.validate();
    }
  };

  /**
   * @param model the reward model (its architecture and likelihood); @param learner the
   * meta-learner; @param options the options.  Call initialize() or setParameters() next.
   */
  explicit MetaTrainer(Model model, Learner learner = {}, Options options = {})
      : model_(std::move(model)), learner_(std::move(learner)), options_(options), adam_(options.outer) {
    options_.validate();
    layout_ = RateLayout::of(model_, learner_.innerSteps());
    const auto& p = learner_.innerLr();
    rho_.setConstant(p.numRates(layout_), static_cast<Scalar>(p.rawFromRate(p.initialRate())));
    gTheta_.resize(model_.numParams());
    gRho_.resize(rho_.size());
  }

  const Model& model() const { return model_; }         //!< the reward model
  const Learner& learner() const { return learner_; }   //!< the meta-learner
  const Options& options() const { return options_; }   //!< the options
  const RateLayout& layout() const { return layout_; }  //!< where the rates apply
  const Vector& parameters() const { return theta_; }   //!< the initial parameters theta
  const Vector& rateParameters() const { return rho_; }  //!< the raw rates rho
  //! The effective inner rates a.
  Vector innerRates() const {
    Vector a;
    detail::effectiveRates(learner_.innerLr(), rho_, a);
    return a;
  }
  const nn::Adam<Scalar>& optimizer() const { return adam_; }  //!< the outer optimiser
  std::int64_t outerSteps() const { return steps_; }            //!< outer steps taken in total

  //! Fresh parameters from the model's initialiser; resets the rates, optimiser and step count.
  template <class Init = nn::UniformFanIn>
  void initialize(Rng& rng, const Init& init = {}) {
    theta_ = model_.initialParameters(rng, init);
    const auto& p = learner_.innerLr();
    rho_.setConstant(p.numRates(layout_), static_cast<Scalar>(p.rawFromRate(p.initialRate())));
    adam_ = nn::Adam<Scalar>(options_.outer);
    steps_ = 0;
  }
  //! Sets theta (numParams() finite values).
  void setParameters(const Vector& theta) {
    constexpr std::string_view where = "metapref::MetaTrainer::setParameters()";
    detail::checkSize(where, "size of `theta`", model_.numParams(), theta.size());
    detail::checkFinite(where, "theta", theta);
    theta_ = theta;
  }
  //! Sets the raw rates rho (the policy's numRates() finite values).
  void setRateParameters(const Vector& rho) {
    constexpr std::string_view where = "metapref::MetaTrainer::setRateParameters()";
    detail::checkSize(where, "size of `rates`", rho_.size(), rho.size());
    detail::checkFinite(where, "rates", rho);
    rho_ = rho;
  }

  /**
   * One outer step on a meta-batch: the learner's meta-gradient, then one Adam step on
   * [theta; rho].  Returns the mean outer loss; if it or the gradient is not finite, nothing is
   * changed and the (non-finite) loss is returned.
   */
  double step(std::span<const Batch> tasks) {
    requireParameters("step");
    const double loss = learner_.metaGradient(model_, theta_, rho_, tasks, gTheta_, gRho_, ws_, options_.threads);
    if (!std::isfinite(loss) || !gTheta_.allFinite() || !gRho_.allFinite())
      return std::isfinite(loss) ? std::numeric_limits<double>::quiet_NaN() : loss;
    const Eigen::Index P = theta_.size(), R = rho_.size();
    if (meta_.size() != P + R) {
      meta_.resize(P + R);
      gMeta_.resize(P + R);
    }
    meta_.head(P) = theta_;
    meta_.tail(R) = rho_;
    gMeta_.head(P) = gTheta_;
    gMeta_.tail(R) = gRho_;
    adam_.step(meta_, gMeta_);
    theta_ = meta_.head(P);
    rho_ = meta_.tail(R);
    ++steps_;
    return loss;
  }

  //! Validation metrics (means over every task of every meta-batch) at the current parameters.
  ValidationReport evaluate(std::span<const std::vector<Batch>> metaBatches) {
    requireParameters("evaluate");
    ValidationReport r;
    for (const auto& mb : metaBatches) {
      detail::checkTasks("metapref::MetaTrainer::evaluate()", model_, std::span<const Batch>(mb));
      detail::evaluateMetaBatch(model_, learner_.innerLr(), layout_, theta_, rho_, std::span<const Batch>(mb), ws_,
                                options_.threads, r);
    }
    if (r.tasks > 0) {
      const double n = r.tasks;
      r.outerLoss /= n;
      r.preAdaptSupportAccuracy /= n;
      r.postAdaptSupportAccuracy /= n;
      r.postAdaptQueryAccuracy /= n;
    }
    return r;
  }
  //! Validation on `batches` meta-batches drawn from a task set.
  ValidationReport evaluate(const TaskSet& tasks, Rng& rng, int batches) {
    MetaBatchSampler<Scalar> sampler(tasks, validationSamplerOptions(tasks));
    std::vector<std::vector<Batch>> mbs(static_cast<std::size_t>(batches));
    for (auto& mb : mbs) sampler.sample(rng, mb);
    return evaluate(mbs);
  }

  /**
   * Runs options().outerSteps outer steps on meta-batches from `train`, validating on fixed
   * meta-batches from `validation` (which may be empty: then nothing is validated or kept).
   * All random draws use `rng`.
   */
  template <class... Callbacks>
  MetaTrainReport train(const TaskSet& train, const TaskSet& validation, Rng& rng, Callbacks&&... callbacks) {
    return trainFrom(nullptr, train, validation, rng, callbacks...);
  }
  /**
   * Continues a train() call from `state` (handed to an onResumePoint() hook) on the same task
   * sets and options, after the trainer's parameters, rates, optimiser and step count were
   * restored to that moment (load() or the fields of its checkpoint()).  `rng` is set to the
   * state's stream.  Ends bit-identically to the uninterrupted call.
   * @throws InvalidArgument if the state does not fit (more steps done than options().outerSteps,
   *         best parameters of another size); FormatError if its random streams are unreadable.
   */
  template <class... Callbacks>
  MetaTrainReport resumeTraining(const MetaTrainState<Scalar>& state, const TaskSet& train, const TaskSet& validation,
                                 Rng& rng, Callbacks&&... callbacks) {
    constexpr std::string_view where = "metapref::MetaTrainer::resumeTraining()";
    if (state.done < 0 || state.done > options_.outerSteps)
      detail::fail(where, "outer steps done in the state", "0.." + std::to_string(options_.outerSteps), state.done);
    if (state.bestTheta.size() != 0 && state.bestTheta.size() != model_.numParams())
      detail::fail(where, "size of the state's best parameters", model_.numParams(), state.bestTheta.size());
    const Eigen::Index rates = state.bestTheta.size() == 0 ? 0 : rho_.size();
    if (state.bestRho.size() != rates) detail::fail(where, "size of the state's best rates", rates, state.bestRho.size());
    return trainFrom(&state, train, validation, rng, callbacks...);
  }

 private:
  template <class... Callbacks>
  MetaTrainReport trainFrom(const MetaTrainState<Scalar>* resume, const TaskSet& train, const TaskSet& validation,
                            Rng& rng, Callbacks&... callbacks) {
    requireParameters("train");
    constexpr bool wantsState = (detail::hasResumePoint<Callbacks, MetaTrainer, MetaTrainState<Scalar>> || ...);
    MetaTrainReport report;
    MetaBatchSampler<Scalar> sampler(train, options_.batches);
    if (resume) detail::rngFromText("metapref::MetaTrainer::resumeTraining()", resume->startRng, rng);
    std::string startRng;
    if constexpr (wantsState) startRng = detail::rngText(rng);
    std::vector<std::vector<Batch>> valid;
    if (!validation.empty()) {
      MetaBatchSampler<Scalar> vs(validation, validationSamplerOptions(validation));
      valid.resize(static_cast<std::size_t>(options_.validationBatches));
      for (auto& mb : valid) vs.sample(rng, mb);
    }
    double bestLoss = std::numeric_limits<double>::infinity();
    Vector bestTheta, bestRho;
    auto validateNow = [&]() {
      if (valid.empty()) return false;
      const ValidationReport v = evaluate(valid);
      report.validations.push_back({steps_, v});
      if (std::isfinite(v.outerLoss) && v.outerLoss < bestLoss) {
        bestLoss = v.outerLoss;
        bestTheta = theta_;
        bestRho = rho_;
        report.bestStep = steps_;
        report.best = v;
      }
      bool stop = false;
      ((stop = detail::callValidation(callbacks, *this, steps_, v) || stop), ...);
      return stop;
    };
    bool stop = false;
    std::int64_t first = 0;
    if (resume) {
      detail::rngFromText("metapref::MetaTrainer::resumeTraining()", resume->rng, rng);
      if (options_.batches.roundRobin) sampler.setPosition(static_cast<std::size_t>(resume->samplerPosition));
      bestLoss = resume->bestLoss;
      bestTheta = resume->bestTheta;
      bestRho = resume->bestRho;
      report = resume->report;
      first = resume->done;
    } else {
      stop = validateNow();
    }
    std::vector<Batch> batch;
    for (std::int64_t s = first; s < options_.outerSteps && !stop; ++s) {
      sampler.sample(rng, batch);
      const double loss = step(batch);
      report.lastOuterLoss = loss;
      if (!std::isfinite(loss)) {
        report.diverged = true;
        break;
      }
      ++report.steps;
      ((stop = detail::callOuterStep(callbacks, *this, steps_, loss) || stop), ...);
      if (stop) report.stoppedByCallback = true;
      const bool last = s + 1 == options_.outerSteps;
      if (!stop && ((options_.evalEvery > 0 && (s + 1) % options_.evalEvery == 0) || last)) {
        stop = validateNow();
        if (stop) report.stoppedByCallback = true;
      }
      if constexpr (wantsState) {
        // The state only where the hooks want it (it copies the best parameters).
        MetaTrainState<Scalar> st;
        st.done = s + 1;
        st.startRng = startRng;
        st.rng = detail::rngText(rng);
        st.samplerPosition = sampler.position();
        st.bestLoss = bestLoss;
        st.bestTheta = bestTheta;
        st.bestRho = bestRho;
        st.report = report;
        bool hookStop = false;
        ((hookStop = detail::callResumePoint(callbacks, *this, st) || hookStop), ...);
        if (hookStop) {
          stop = true;
          report.stoppedByCallback = true;
        }
      }
    }
    if (options_.keepBest && report.bestStep >= 0) {
      theta_ = bestTheta;
      rho_ = bestRho;
    }
    return report;
  }

 public:

  // ---- checkpoints ----

  //! Everything this trainer would save.
  MetaCheckpoint<Scalar> checkpoint() const {
    MetaCheckpoint<Scalar> c;
    c.architecture = ModelArchitecture::of(model_);
    c.learner = learner_.name();
    c.innerLr = learner_.innerLr().name();
    c.positiveRates = learner_.innerLr().positive();
    c.innerSteps = learner_.innerSteps();
    c.outerSteps = steps_;
    c.theta = theta_;
    c.rates = rho_;
    c.optimizer = adam_;
    return c;
  }
  //! Writes the checkpoint atomically to `path`.
  void save(const std::filesystem::path& path) const {
    requireParameters("save");
    saveMetaCheckpoint(path, checkpoint());
  }
  /**
   * Reads a checkpoint and, only if it fully parses and matches this trainer's model and learner,
   * replaces the parameters, rates, optimiser state and step count.
   * @throws FormatError (truncated, corrupted, other version, other architecture), IoError.
   */
  void load(const std::filesystem::path& path) {
    restore(loadMetaCheckpoint<Scalar>(path), "metapref::MetaTrainer::load(`" + path.string() + "`)");
  }
  //! As load(), from a checkpoint in memory (`where` names it in messages).
  void restore(MetaCheckpoint<Scalar> c, std::string_view where = "metapref::MetaTrainer::restore()") {
    checkCompatible(where, c);
    theta_ = std::move(c.theta);
    rho_ = std::move(c.rates);
    adam_ = std::move(c.optimizer);
    steps_ = c.outerSteps;
  }
  //! Throws FormatError naming the first field where `c` does not fit this trainer.
  void checkCompatible(std::string_view where, const MetaCheckpoint<Scalar>& c) const {
    checkArchitecture(where, ModelArchitecture::of(model_), c.architecture);
    auto mismatch = [&](const char* what, const auto& expected, const auto& got) {
      detail::fail<FormatError>(where, std::string("other architecture: ") + what, expected, got);
    };
    if (c.learner != learner_.name()) mismatch("meta-learner", learner_.name(), c.learner);
    if (c.innerLr != learner_.innerLr().name()) mismatch("inner learning-rate policy", learner_.innerLr().name(), c.innerLr);
    if (c.positiveRates != learner_.innerLr().positive())
      mismatch("positive-rate parameterisation", learner_.innerLr().positive(), c.positiveRates);
    if (c.innerSteps != learner_.innerSteps()) mismatch("inner steps", learner_.innerSteps(), c.innerSteps);
    if (c.theta.size() != model_.numParams()) mismatch("number of parameters", model_.numParams(), c.theta.size());
    if (c.rates.size() != rho_.size()) mismatch("number of inner rates", rho_.size(), c.rates.size());
  }

 private:
  void requireParameters(const char* method) const {
    if (theta_.size() != model_.numParams())
      detail::fail(std::string("metapref::MetaTrainer::") + method + "()", "parameters",
                   "initialize(), setParameters() or load() first", "no parameters");
  }
  SamplerOptions validationSamplerOptions(const TaskSet& tasks) const {
    SamplerOptions o = options_.batches;
    if (!o.roundRobin && static_cast<std::size_t>(o.tasksPerBatch) > tasks.size()) o.roundRobin = true;
    return o;
  }

  Model model_;
  Learner learner_;
  Options options_;
  RateLayout layout_;
  Vector theta_, rho_, gTheta_, gRho_, meta_, gMeta_;
  nn::Adam<Scalar> adam_;
  MetaWorkspace<Model> ws_;
  std::int64_t steps_ = 0;
};

}  // namespace metapref

#endif
