# @package processor
name: none
