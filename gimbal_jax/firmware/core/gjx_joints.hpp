// The most joints any part of the core handles (the protocol's and the exported solver's).
#pragma once

namespace gjx {

constexpr unsigned kMaxJoints = 5;  // protocol.MAX_JOINTS (INFO is the longest per-joint frame)

}  // namespace gjx
