#pragma once
//! \file labels.h
//! \brief Names of bone labels under the label conventions osteomap knows (VerSe, TotalSegmentator, and the
//! wrist phantom's own: 1 scaphoid … 8 hamate, 9 radius, 10 ulna, 11–15 mc1–mc5, see algorithms/wrist_phantom.h).
#include <optional>
#include <string>

namespace osteomap {

enum class LabelConvention { None, Verse, TotalSeg, Wrist };

//! Parses "verse", "totalseg", "wrist" or "none". \throw InvalidInput otherwise.
LabelConvention parse_label_convention(const std::string& s);

//! Anatomical name of a label ("L3", "T12", "C1", "S1", "rib_left_3", "femur_left", "scaphoid"), or nullopt when the
//! convention does not name it (or is None).
std::optional<std::string> label_name(int label, LabelConvention convention);

//! True when the label is a vertebra (C1–L6, T13, S1) under the convention.
bool is_vertebra(int label, LabelConvention convention);

//! File stem for a label: its name when known, else "label_<N>".
std::string label_stem(int label, LabelConvention convention);

}  // namespace osteomap
