// dataset::choosePartition's refusal of another node's data set, with how the right one is made:
// metawall-prep's option, which the library does not name. renderd words it the same.
#pragma once

#include "metawall/core/result.h"
#include "metawall/dataset/dataset.h"

namespace metawall::launch {

// `error` with " (metawall-prep --node HOST writes a node's data set)" when `why` is kOtherNode,
// else `error` as it is.
inline core::Error withPrepNodeHint(const core::Error& error, dataset::PartitionRefusal why) {
  if (why != dataset::PartitionRefusal::kOtherNode) return error;
  return core::Error(error.message() + " (metawall-prep --node HOST writes a node's data set)");
}

}  // namespace metawall::launch
