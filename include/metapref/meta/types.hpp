/**
 * @file meta/types.hpp
 * @brief Plain data shared by the meta-learners, the trainer and the online updaters: the rate
 *        layout, one task's support/query batches, workspaces and reports.  MIT License.
 */
#ifndef METAPREF_META_TYPES_HPP
#define METAPREF_META_TYPES_HPP

#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "metapref/preference/batch.hpp"

namespace metapref {

/**
 * Where the parameter tensors sit in an ensemble's flat parameter vector, as an inner
 * learning-rate policy sees it: E members of P parameters each, the member network's tensors
 * (offset and size inside one member), and the number K of inner steps.
 */
struct RateLayout {
  Eigen::Index members = 1;       //!< E
  Eigen::Index memberParams = 0;  //!< P
  std::vector<Eigen::Index> tensorOffset;  //!< offset of each tensor inside a member
  std::vector<Eigen::Index> tensorSize;    //!< number of entries of each tensor
  int innerSteps = 1;                      //!< K

  //! Number of tensors of one member (2 L for an L-layer Mlp).
  Eigen::Index tensors() const { return static_cast<Eigen::Index>(tensorOffset.size()); }
  //! E P.
  Eigen::Index numParams() const { return members * memberParams; }

  //! The layout of a reward model's ensemble with K inner steps.
  template <class Model>
  static RateLayout of(const Model& model, int innerSteps) {
    RateLayout l;
    l.members = model.members();
    l.memberParams = model.net().numParams();
    for (const auto& t : model.net().tensors()) {
      l.tensorOffset.push_back(t.offset);
      l.tensorSize.push_back(t.size());
    }
    l.innerSteps = innerSteps;
    return l;
  }
};

//! One task of a meta-batch: a support set (inner steps) and a disjoint query set (outer loss).
template <class S>
struct TaskBatch {
  PreferenceBatch<S> support;  //!< the comparisons the inner steps descend on
  PreferenceBatch<S> query;    //!< the comparisons of the outer loss
  std::size_t task = 0;        //!< index of the task in its TaskSet
};

//! What one online update (few-shot adaptation or a baseline's training round) did.
struct UpdateReport {
  int epochs = 0;               //!< epochs run over the labels
  double finalAccuracy = 0.0;   //!< accuracy of the last epoch (pre-update predictions, E x B mean)
  double finalLoss = 0.0;       //!< mean ensemble loss of the last epoch's minibatches
  bool fellBackToAdam = false;  //!< whether the few-shot adapter switched to its Adam fallback
};

//! Per-task intermediates of one meta-gradient, kept across outer steps so nothing is reallocated.
template <class Model>
struct MetaTaskWorkspace {
  using Vector = typename Model::Vector;
  std::vector<typename Model::Workspace> steps;  //!< K support steps, then the query (K + 1)
  typename Model::Workspace evaluation;          //!< post-adaptation support evaluation
  std::vector<Vector> theta;                     //!< theta_0 .. theta_K
  std::vector<Vector> grad;                      //!< g_0 .. g_{K-1}
  Vector lambda, direction, hv;                  //!< adjoint, a (.) lambda and H (a (.) lambda)
  Eigen::VectorXd rateGrad;                      //!< dL/da for this task (double accumulation)
  double queryLoss = 0.0;                        //!< L_query(theta_K)
  double preSupportAccuracy = 0.0;               //!< support accuracy at theta_0
  double postSupportAccuracy = 0.0;              //!< support accuracy at theta_K (evaluation only)
  double postQueryAccuracy = 0.0;                //!< query accuracy at theta_K
};

//! Workspaces of a meta-batch: one per task, plus a copy of the model with one member thread.
template <class Model>
struct MetaWorkspace {
  std::optional<Model> model;                      //!< the model with threads() == 1
  std::vector<MetaTaskWorkspace<Model>> tasks;     //!< one per task of the meta-batch
  typename Model::Vector rates;                    //!< effective inner rates a
  Eigen::VectorXd rateGrad;                        //!< dL/da summed over tasks in task order
};

//! Metrics of a set of validation meta-batches (means over all tasks).
struct ValidationReport {
  double outerLoss = 0.0;                 //!< mean query loss at the adapted parameters
  double preAdaptSupportAccuracy = 0.0;   //!< support accuracy before the first inner step
  double postAdaptSupportAccuracy = 0.0;  //!< support accuracy after the last inner step
  double postAdaptQueryAccuracy = 0.0;    //!< query accuracy after the last inner step
  int tasks = 0;                          //!< tasks evaluated
};

}  // namespace metapref

#endif
