// Tests of core/labels: VerSe and TotalSegmentator label names.
#include "osteomap/core/errors.h"
#include "osteomap/core/labels.h"
#include "support.h"

using namespace osteomap;

TEST_CASE("labels: VerSe ids", "[core][labels]") {
  const auto V = LabelConvention::Verse;
  CHECK(label_name(1, V) == std::string("C1"));
  CHECK(label_name(7, V) == std::string("C7"));
  CHECK(label_name(8, V) == std::string("T1"));
  CHECK(label_name(19, V) == std::string("T12"));
  CHECK(label_name(20, V) == std::string("L1"));
  CHECK(label_name(24, V) == std::string("L5"));
  CHECK(label_name(25, V) == std::string("L6"));
  CHECK(label_name(28, V) == std::string("T13"));
  CHECK_FALSE(label_name(27, V).has_value());
  CHECK(is_vertebra(22, V));
  CHECK(is_vertebra(28, V));
  CHECK_FALSE(is_vertebra(26, V));
  CHECK(label_stem(22, V) == "L3");
  CHECK(label_stem(99, V) == "label_99");
}

TEST_CASE("labels: TotalSegmentator total ids", "[core][labels]") {
  const auto T = LabelConvention::TotalSeg;
  CHECK(label_name(26, T) == std::string("S1"));
  CHECK(label_name(27, T) == std::string("L5"));
  CHECK(label_name(31, T) == std::string("L1"));
  CHECK(label_name(32, T) == std::string("T12"));
  CHECK(label_name(43, T) == std::string("T1"));
  CHECK(label_name(44, T) == std::string("C7"));
  CHECK(label_name(50, T) == std::string("C1"));
  CHECK(label_name(25, T) == std::string("sacrum"));
  CHECK(label_name(75, T) == std::string("femur_left"));
  CHECK(label_name(92, T) == std::string("rib_left_1"));
  CHECK(label_name(115, T) == std::string("rib_right_12"));
  CHECK(label_name(116, T) == std::string("sternum"));
  CHECK(is_vertebra(33, T));
  CHECK_FALSE(is_vertebra(92, T));
  CHECK_FALSE(label_name(22, LabelConvention::None).has_value());
  CHECK(label_stem(22, LabelConvention::None) == "label_22");
  CHECK(parse_label_convention("totalseg") == T);
  REQUIRE_THROWS_AS(parse_label_convention("nnunet"), InvalidInput);
}
