#pragma once
//! \file labels.h
//! \brief Names of bone labels under the label conventions osteomap knows (VerSe, TotalSegmentator, and the
//! wrist phantom's own: 1 scaphoid … 8 hamate, 9 radius, 10 ulna, 11–15 mc1–mc5, see algorithms/wrist_phantom.h).
#include <array>
#include <optional>
#include <string>

#include "osteomap/core/enum_names.h"

namespace osteomap {

enum class LabelConvention { None, Verse, TotalSeg, Wrist };
template <>
struct EnumNames<LabelConvention> {
  static constexpr const char* what = "label convention";
  static constexpr std::array<EnumName<LabelConvention>, 4> names{{{LabelConvention::Verse, "verse"},
                                                                   {LabelConvention::TotalSeg, "totalseg"},
                                                                   {LabelConvention::Wrist, "wrist"},
                                                                   {LabelConvention::None, "none"}}};
};

//! Parses "verse", "totalseg", "wrist" or "none" (parse_enum). \throw InvalidOption otherwise.
LabelConvention parse_label_convention(const std::string& s);

//! Anatomical name of a label ("L3", "T12", "C1", "S1", "rib_left_3", "femur_left", "scaphoid"), or nullopt when the
//! convention does not name it (or is None).
std::optional<std::string> label_name(int label, LabelConvention convention);

//! True when the label is a vertebra (C1–L6, T13, S1) under the convention.
bool is_vertebra(int label, LabelConvention convention);

//! Position along the spine in VerSe ids (C1 = 1 … T12 = 19, T13 = 19.5, L1 = 20 … L6 = 25, S1 = 26), for a
//! vertebra of any convention (matched by name); the label itself when the convention does not name it as a
//! vertebra. Used to order vertebrae cranio-caudally and to detrend along the spine.
double spine_level(int label, LabelConvention convention);

//! File stem for a label: its name when known, else "label_<N>".
std::string label_stem(int label, LabelConvention convention);

}  // namespace osteomap
