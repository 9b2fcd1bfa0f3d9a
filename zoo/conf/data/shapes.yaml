# @package data
source: shapes
