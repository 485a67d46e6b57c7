/**
 * @file nn.hpp
 * @brief Module header: networks, ensembles, initialisers and optimisers.  MIT License.
 */
#ifndef METAPREF_NN_HPP
#define METAPREF_NN_HPP

#include "metapref/nn/activation.hpp"
#include "metapref/nn/concepts.hpp"
#include "metapref/nn/ensemble.hpp"
#include "metapref/nn/init.hpp"
#include "metapref/nn/kernels.hpp"
#include "metapref/nn/mlp.hpp"
#include "metapref/nn/optimizer.hpp"

#endif
